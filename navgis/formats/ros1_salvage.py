"""What a ROS 1 bag cut short still holds: its complete chunks, read in order without the index.

rosbags (like rosbag itself) opens a bag through the index at its end, so a bag cut while
recording, even by one byte, opens as nothing. Its chunks before the cut are whole, and each
carries its connections and messages: this walks the records one by one (format 2.0: a header of
`name=value` fields, then the data) and yields the messages of every chunk that decompresses, up
to the first record that is not whole. By hand because no library reads an unindexed bag; ROS's
own answer is `rosbag reindex`, which needs ROS 1 installed.
"""

from __future__ import annotations

import bz2
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

MAGIC = b"#ROSBAG V2.0\n"
OP_MSG, OP_CHUNK, OP_CONN = 0x02, 0x05, 0x07


def _fields(header: bytes) -> dict[str, bytes]:
    out, at = {}, 0
    while at + 4 <= len(header):
        (n,) = struct.unpack_from("<I", header, at)
        at += 4
        name, _, value = header[at:at + n].partition(b"=")
        out[name.decode("ascii", "replace")] = value
        at += n
    return out


def _records(data: bytes, limit: int) -> Iterator[tuple[dict[str, bytes], bytes, int]]:
    """(header fields, data, end offset) of each whole record in data[at:]; stops at the first cut one."""
    at = 0
    while at + 4 <= limit:
        (hl,) = struct.unpack_from("<I", data, at)
        if at + 4 + hl + 4 > limit:
            return
        header = data[at + 4:at + 4 + hl]
        (dl,) = struct.unpack_from("<I", data, at + 4 + hl)
        end = at + 8 + hl + dl
        if end > limit:
            return
        yield _fields(header), data[at + 8 + hl:end], end
        at = end


def _ros2_name(msgtype: str) -> str:
    pkg, _, name = msgtype.partition("/")
    return msgtype if "/msg/" in msgtype else f"{pkg}/msg/{name}"


def salvage(path: Path, wanted, damage: list[str]) -> Iterator[tuple[str, str, int, Any]]:  # noqa: ANN001
    """(topic, ROS 2 type name, time ns, message) of every message in the bag's whole chunks."""
    import lz4.frame
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    data = path.read_bytes()
    if not data.startswith(MAGIC):
        return
    # ROS 1 messages differ from ROS 2's (a Header has a seq): their types come from the bag's own
    # connection records, as rosbags' reader takes them, over ROS 1 Noetic's standard ones
    store = get_typestore(Stores.ROS1_NOETIC)
    conns: dict[int, tuple[str, str]] = {}
    chunks = bad = 0
    end = len(MAGIC)
    for fields, body, end_rel in _records(data[len(MAGIC):], len(data) - len(MAGIC)):
        end = len(MAGIC) + end_rel
        if fields.get("op", b"\x00")[:1] != bytes([OP_CHUNK]):
            continue
        comp = fields.get("compression", b"none")
        try:
            raw = body if comp == b"none" else bz2.decompress(body) if comp == b"bz2" else lz4.frame.decompress(body)
        except (OSError, ValueError, RuntimeError):
            bad += 1
            continue
        chunks += 1
        for f, payload, _ in _records(raw, len(raw)):
            op = f.get("op", b"\x00")[:1]
            if op == bytes([OP_CONN]) and len(f.get("conn", b"")) == 4:
                cid = struct.unpack("<I", f["conn"])[0]
                info = _fields(payload)
                typename = _ros2_name(info.get("type", b"").decode("ascii", "replace"))
                conns[cid] = (f.get("topic", b"").decode("utf-8", "replace"), typename)
                if typename not in store.types and info.get("message_definition"):
                    try:
                        store.register(get_types_from_msg(info["message_definition"].decode("utf-8", "replace"),
                                                          typename))
                    except Exception:  # noqa: BLE001 - a definition rosbags cannot parse: its messages are skipped
                        pass
            elif op == bytes([OP_MSG]) and len(f.get("conn", b"")) == 4 and len(f.get("time", b"")) == 8:
                topic, typename = conns.get(struct.unpack("<I", f["conn"])[0], ("", ""))
                if not wanted(typename) or typename not in store.types:
                    continue
                sec, nsec = struct.unpack("<II", f["time"])
                try:
                    msg = store.deserialize_ros1(payload, typename)
                except Exception:  # noqa: BLE001 - a payload damaged inside a whole chunk: skip it
                    continue
                yield topic, typename, sec * 1_000_000_000 + nsec, msg
    damage.append(f"the bag's index is missing or damaged (cut short at byte {end:,} of {len(data):,}?): read "
                  f"the {chunks} whole chunk(s) before it{f', {bad} damaged ones skipped' if bad else ''}; "
                  "`rosbag reindex` (ROS 1) repairs the file itself")
