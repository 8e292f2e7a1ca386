from navgis.cli.main import main

main()
