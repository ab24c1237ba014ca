//! A policy file as readable text: what `reins inspect` prints and what the golden
//! description files hold.

use std::fmt::Write;

use model_format::{op_io, op_name, DType, FormatError, PolicyFile, ScalarKind};
use runtime::actions::ActionConfig;

fn scalar_name(id: u8) -> &'static str {
    match id {
        x if x == ScalarKind::Throttle as u8 => "throttle",
        x if x == ScalarKind::Speed as u8 => "speed",
        x if x == ScalarKind::Steer as u8 => "steer",
        x if x == ScalarKind::LaneOffset as u8 => "lane_offset",
        _ => "heading",
    }
}

fn dims(d: &[u16]) -> String {
    let v: Vec<String> = d.iter().map(|x| x.to_string()).collect();
    format!("[{}]", v.join("x"))
}

/// Decodes and describes `bytes`: header, ops with shapes, arena, MACs, provenance, CRC.
pub fn describe(bytes: &[u8]) -> Result<String, FormatError> {
    let f = PolicyFile::parse(bytes)?;
    let h = &f.header;
    let mut s = String::new();
    let p = &h.provenance;
    let config = ActionConfig::from_id(h.action_space.config);
    let _ = writeln!(
        s,
        "reins policy file, format version {}",
        model_format::FORMAT_VERSION
    );
    let _ = writeln!(s, "bytes          {}", f.len);
    let _ = writeln!(s, "crc32          {:#010x}", f.crc);
    let _ = writeln!(s, "label          {}", p.label);
    let _ = writeln!(s, "steps          {}", p.steps);
    let _ = writeln!(s, "seed           {}", p.seed);
    let _ = writeln!(s, "revision       {}", p.source_revision);
    let _ = writeln!(s, "note           {}", p.note);
    let o = &h.observation;
    let order: Vec<&str> = o.scalar_order.iter().map(|k| scalar_name(*k)).collect();
    let _ = writeln!(
        s,
        "observation    {} frames of {}x{}x{} u8, scalars [{}]",
        o.stack,
        o.frame_height,
        o.frame_width,
        o.frame_channels,
        order.join(", ")
    );
    let _ = writeln!(
        s,
        "obs features   {:#04x}: {}",
        o.features,
        crate::obs_check::describe(o.features)
    );
    let a = &h.action_space;
    let _ = writeln!(
        s,
        "action space   {} (id {}), {} actions = {} steering x throttle {:?} milli",
        config.map(|c| c.paper_label()).unwrap_or("unknown"),
        a.config,
        a.actions,
        a.steer_count,
        a.throttle_milli
    );
    let latent = f.tensors()[h.io.latent as usize].dtype;
    let _ = writeln!(
        s,
        "activations    {} (weights int8; the frame int8)",
        latent.name()
    );
    let _ = writeln!(s, "arena          {} bytes", h.arena_bytes);
    let _ = writeln!(s, "MACs per step  {}", h.macs_per_step);
    let _ = writeln!(
        s,
        "io             frame t{} latent t{} history t{} scalars t{} logits t{} value t{}; encoder = ops 0..{}",
        h.io.frame, h.io.latent, h.io.history, h.io.scalars, h.io.logits, h.io.value, h.io.encoder_ops
    );
    let _ = writeln!(s, "tensors        {}", h.tensor_count);
    for (i, t) in f.tensors().iter().enumerate() {
        let _ = writeln!(
            s,
            "  t{i:<3} {:>4} {:<12} scale {:.6e} zp {:>4} @ {}",
            match t.dtype {
                DType::I8 => "i8",
                DType::I16 => "i16",
                DType::I32 => "i32",
            },
            dims(t.dims()),
            t.scale,
            t.zero_point,
            t.offset
        );
    }
    let _ = writeln!(s, "ops            {}", h.op_count);
    for (i, op) in f.ops().enumerate() {
        let io = op_io(op);
        let ins: Vec<String> = io
            .inputs()
            .iter()
            .map(|t| format!("t{t}{}", dims(f.tensors()[*t as usize].dims())))
            .collect();
        let out = &f.tensors()[io.output as usize];
        let macs = model_format::check_op(i as u16, op, f.tensors())?;
        let _ = writeln!(
            s,
            "  {i:<3} {:<16} {} -> t{}{}  MACs {}",
            op_name(op),
            ins.join(" + "),
            io.output,
            dims(out.dims()),
            macs
        );
    }
    Ok(s)
}
