"""A reins log rewritten by the Python `mcap` writer (another MCAP library) replays as the
original does: the same schemas, channels and messages, with the run metadata and the policy
attachment written after messages, which the MCAP spec allows. With a summary section
replay finds them through its indexes; without one, by one pass over the file."""

import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer

import reins
from conftest import LOG


def rewrite(src, dst, summary):
    with open(src, "rb") as f:
        r = make_reader(f)
        header = r.get_header()
        messages = list(r.iter_messages())
        metadata = list(r.iter_metadata())
        attachments = list(r.iter_attachments())
    assert {m.name for m in metadata} == {"reins.run", "reins.summary"}
    assert len(attachments) == 1
    with open(dst, "wb") as out:
        w = Writer(
            out,
            compression=CompressionType.ZSTD,
            index_types=IndexType.ALL if summary else IndexType.NONE,
            use_summary_offsets=summary,
            repeat_channels=summary,
            repeat_schemas=summary,
        )
        w.start(profile=header.profile, library="python mcap (reins test)")
        schemas, channels = {}, {}
        for schema, channel, m in messages:
            if schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = w.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema.id], channel.metadata
                )
            w.add_message(channels[channel.id], m.log_time, m.data, m.publish_time, m.sequence)
        for md in metadata:
            w.add_metadata(md.name, md.metadata)
        for a in attachments:
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        w.finish()
    return len(messages)


@pytest.mark.parametrize("summary", [True, False], ids=["summary", "no-summary"])
def test_a_log_rewritten_with_metadata_and_policy_last_replays_identically(tmp_path, summary):
    dst = tmp_path / "rewritten.mcap"
    n = rewrite(LOG, dst, summary)
    # The rewrite really puts the run metadata and the policy after messages (the Python
    # writer flushes them at once, between the chunks it has written and the last one).
    with open(dst, "rb") as f:
        kinds = [type(r).__name__ for r in StreamReader(f, skip_magic=False).records]
    first_messages = min(i for i, k in enumerate(kinds) if k in ("Message", "Chunk"))
    assert kinds.index("Metadata") > first_messages
    assert kinds.index("Attachment") > first_messages
    assert n > 0
    assert reins.replay(dst) is None
    assert reins.read_log(dst)["meta"] == reins.read_log(LOG)["meta"]
