"""Complete a bag left by a killed writer.

:func:`recover_bag` writes a complete copy, :func:`repair_bag` completes it in place.
"""

from __future__ import annotations

import os
from pathlib import Path

from rosbags.rosbag2 import Reader
import yaml

from uvms_bringup.bag_reader import _mcap_file, bag_info, BagInfo, iter_raw
from uvms_bringup.bag_writer import _atomic_write, BagWriter, SIDECAR


def recover_bag(src: str | Path, dst: str | Path) -> BagInfo:
    """Re-write a bag left by a killed writer (no summary, no ``metadata.yaml``) as a complete one.

    Returns the :class:`BagInfo` of the new bag at ``dst`` (must not exist). The sidecar's
    ``custom_data`` is carried over, with ``recovered_from`` added.
    """
    src = Path(src)
    old = bag_info(src)
    with BagWriter(dst, {**old.custom_data, 'recovered_from': str(src)}) as out:
        for msg in iter_raw(src):
            out.write_raw(msg.topic, msg.msgtype, msg.stamp_ns, msg.data)
    return bag_info(dst)


def repair_bag(path: str | Path) -> str:
    """Complete, in place, a bag whose writer was killed; return what was done.

    A SIGKILLed recorder leaves an MCAP file without summary and footer and no
    ``metadata.yaml``; rosbags (and ``ros2 bag``) refuse it. ``ros2 bag reindex`` only writes
    ``metadata.yaml``, which is not enough here: rosbags' MCAP reader needs the file's
    footer. This re-writes every message up to the last complete record (same order,
    stamps and bytes) into a complete MCAP under the original file name, writes
    ``metadata.yaml`` (counts, topics, ``custom_data`` from the sidecar plus
    ``repaired_from_truncated``), removes the sidecar, and keeps the original file as
    ``<name>.mcap.truncated``. A complete bag is left untouched.

    Raises
    ------
    FileNotFoundError
        ``path`` holds neither ``metadata.yaml`` nor an ``.mcap`` file.
    ValueError
        ``path`` has a ``metadata.yaml`` that rosbags cannot open.
    """
    import shutil

    from rosbags.rosbag2 import ReaderError

    path = Path(path)
    if (path / 'metadata.yaml').is_file():
        try:
            with Reader(path):
                pass
        except ReaderError as exc:
            raise ValueError(f'has a metadata.yaml but rosbags cannot open it: {exc}') from exc
        return f'{path}: complete (metadata.yaml present, rosbags opens it): nothing to do'
    mcap_path = _mcap_file(path)
    work = path / '.uvms_repair'
    if work.exists():
        shutil.rmtree(work)
    work.mkdir()
    tmp = work / path.name
    old = bag_info(path)
    with BagWriter(tmp, {**old.custom_data, 'repaired_from_truncated': mcap_path.name}) as out:
        for msg in iter_raw(path):
            out.write_raw(msg.topic, msg.msgtype, msg.stamp_ns, msg.data)
        counts = dict(out.counts)
    kept = mcap_path.with_name(mcap_path.name + '.truncated')
    os.replace(mcap_path, kept)
    os.replace(tmp / f'{tmp.name}.mcap', mcap_path)
    doc = yaml.safe_load((tmp / 'metadata.yaml').read_text(encoding='utf-8'))
    info = doc['rosbag2_bagfile_information']
    info['relative_file_paths'] = [mcap_path.name]
    for entry in info.get('files') or []:
        entry['path'] = mcap_path.name
    _atomic_write(path / 'metadata.yaml',
                  yaml.safe_dump(doc, default_flow_style=False, sort_keys=False))
    (path / SIDECAR).unlink(missing_ok=True)
    shutil.rmtree(work)
    return (f'{path}: repaired: {sum(counts.values())} messages on {len(counts)} topics (up '
            f'to the last complete record) in {mcap_path.name}, metadata.yaml written; the '
            f'truncated original is kept as {kept.name}')
