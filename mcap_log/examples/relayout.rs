//! Rewrites a reins log with the `mcap` crate's own writer, the way another MCAP library
//! might: every message first, then the metadata records and attachments (the MCAP spec
//! allows them anywhere), so replay must find the run metadata and the policy after the
//! messages. Also makes seeds for the `replay` fuzz target (`plain`: no chunks, no
//! compression, so mutations reach the JSON messages instead of breaking zstd frames).
//!
//! `cargo run -p mcap_log --example relayout -- IN.mcap OUT.mcap LAYOUT [MESSAGES]`, LAYOUT
//! one of `summary` (zstd chunks and a summary with indexes), `nosummary` (zstd chunks, no
//! summary) or `plain` (no chunks, no compression, no summary); MESSAGES keeps only the
//! first that many messages (a small fuzz seed).

use std::io::BufWriter;
use std::process::ExitCode;

use mcap::records::Record;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (input, output, layout, max) = match args.as_slice() {
        [i, o, l] => (i, o, l, None),
        [i, o, l, n] => match n.parse::<u64>() {
            Ok(n) => (i, o, l, Some(n)),
            Err(_) => {
                eprintln!("MESSAGES: expected a count, found {n:?}");
                return ExitCode::from(2);
            }
        },
        _ => {
            eprintln!("usage: relayout IN.mcap OUT.mcap summary|nosummary|plain [MESSAGES]");
            return ExitCode::from(2);
        }
    };
    let opts = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0);
    let opts = match layout.as_str() {
        "summary" => opts,
        "nosummary" => opts.emit_summary_records(false).emit_summary_offsets(false),
        "plain" => opts
            .compression(None)
            .use_chunks(false)
            .emit_summary_records(false)
            .emit_summary_offsets(false),
        other => {
            eprintln!("LAYOUT: expected summary, nosummary or plain, found {other:?}");
            return ExitCode::from(2);
        }
    };
    match relayout(input, output, opts, max.unwrap_or(u64::MAX)) {
        Ok(n) => {
            println!("{output}: {n} messages, then the metadata and attachments");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

/// Reads the whole input (a tool for small logs, unlike the library's streaming reader).
fn relayout(input: &str, output: &str, opts: mcap::WriteOptions, max: u64) -> Result<u64, String> {
    let bytes = std::fs::read(input).map_err(|e| format!("{input}: {e}"))?;
    let file = std::fs::File::create(output).map_err(|e| format!("{output}: {e}"))?;
    let err = |e: mcap::McapError| format!("{input}: {e}");
    let mut w = opts.create(BufWriter::new(file)).map_err(err)?;
    let mut n = 0;
    for m in mcap::MessageStream::new(&bytes).map_err(err)? {
        if n == max {
            break;
        }
        w.write(&m.map_err(err)?).map_err(err)?;
        n += 1;
    }
    for rec in mcap::read::LinearReader::new(&bytes).map_err(err)? {
        match rec.map_err(err)? {
            Record::Metadata(m) => w.write_metadata(&m).map_err(err)?,
            Record::Attachment { header, data, .. } => w
                .attach(&mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data,
                })
                .map_err(err)?,
            _ => {}
        }
    }
    w.finish().map_err(err)?;
    Ok(n)
}
