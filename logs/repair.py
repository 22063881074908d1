"""A truncated recording (its writer killed: no summary, no footer) rewritten as a
complete, indexed MCAP file that every reader opens — what `mcap recover` does: every
record up to the damage is read in file order and written again through a fresh
writer, which adds chunk and message indexes, statistics, the summary and the footer."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import InvalidMagic
from mcap.records import Attachment, Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from planner.outfile import written

from .errors import LogError
from .flightlog import MCAP_MAGIC
from .infile import open_log


@dataclass(frozen=True)
class Repaired:
    path: Path
    messages: int
    attachments: int
    metadata: int
    was_complete: bool      # the source already had its footer (rewritten all the same)
    damage: str             # what ended the reading of a damaged source, "" if nothing


def repair(source: str | Path, out: str | Path) -> Repaired:
    """Rewrite `source` into `out` (a new file; never the source itself)."""
    source, out = Path(source), Path(out)
    if out.resolve() == source.resolve():
        raise LogError(f"repair: --out {out} is the recording itself; write the repaired file elsewhere")
    if out.is_dir():
        raise LogError(f"repair: --out {out} is a directory; give a file name such as {out / source.name}")
    if out.exists() and not out.is_file():   # a rename would put a file where a device or FIFO was
        raise LogError(f"repair: --out {out} is not a regular file (a device or FIFO); give a file name")
    f = open_log(source)
    with f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise LogError(f"{source}: not an MCAP file (bad magic bytes)")
        f.seek(0)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            # Claimed, through a temporary name of its own: the repaired file is there whole or not at all.
            with written(out) as g:
                counts, complete, damage = _copy(f, g)
        except OSError as exc:   # a full disk: nothing half-written is left
            raise LogError(f"repair: --out {out}: cannot write ({exc.strerror or exc}); nothing was written") from None
    return Repaired(out, counts["messages"], counts["attachments"], counts["metadata"], complete, damage)


def _copy(f, g) -> tuple[dict, bool, str]:
    """Every record of the MCAP stream `f` that can be read, written anew to `g`."""
    writer = Writer(g, compression=CompressionType.ZSTD, enable_data_crcs=True)
    writer.start(profile="", library="flighttest repair")
    counts = {"messages": 0, "attachments": 0, "metadata": 0}
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    complete, damage = False, ""
    try:
        for record in StreamReader(f, record_size_limit=1 << 30).records:
            if isinstance(record, Schema) and record.id not in schemas:
                schemas[record.id] = writer.register_schema(record.name, record.encoding, record.data)
            elif isinstance(record, Channel) and record.id not in channels:
                channels[record.id] = writer.register_channel(
                    record.topic, record.message_encoding, schemas.get(record.schema_id, 0),
                    dict(record.metadata))
            elif isinstance(record, Message) and record.channel_id in channels:
                writer.add_message(channels[record.channel_id], log_time=record.log_time,
                                   data=record.data, publish_time=record.publish_time,
                                   sequence=record.sequence)
                counts["messages"] += 1
            elif isinstance(record, Attachment):
                writer.add_attachment(record.create_time, record.log_time, record.name,
                                      record.media_type, record.data)
                counts["attachments"] += 1
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
                counts["metadata"] += 1
            elif isinstance(record, Footer):
                complete = True
    except InvalidMagic:
        complete = True   # only the trailing magic is damaged
    except OSError:   # writing failed (the disk): not damage of the source
        raise
    except Exception as exc:   # the damage: everything before it is kept
        damage = (type(exc).__name__ + (f": {exc}" if str(exc) else ""))[:200]
    writer.finish()
    return counts, complete, damage
