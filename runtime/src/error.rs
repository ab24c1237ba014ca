//! Why a policy file could not be loaded (every such refusal happens in `Policy::new`, never
//! in `step`), or a kernel path not chosen (`Policy::set_kernel_path`).

use crate::kernels::KernelPath;
use model_format::FormatError;

/// A policy could not be loaded, or a kernel path not chosen. Each variant carries the
/// numbers that show why.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The file itself was refused by `model_format` (truncated, corrupted, inconsistent).
    #[error("invalid policy file: {0}")]
    Format(#[from] FormatError),
    /// The caller's arena is smaller than the file says it needs.
    #[error("arena too small: the policy needs {needed} bytes, {available} were given")]
    ArenaTooSmall { needed: u32, available: usize },
    /// The action-space id is none of the nine configurations this build knows.
    #[error("unknown action configuration id {id} (this build knows 0..9)")]
    UnknownActionConfig { id: u8 },
    /// The file's logit count disagrees with its configuration.
    #[error(
        "action space {config}: the file has {file} actions, the configuration has {expected}"
    )]
    ActionCountMismatch {
        config: &'static str,
        file: u16,
        expected: u16,
    },
    /// The file's steering-choice count disagrees with its configuration.
    #[error("action space {config}: the file has {file} steering choices, the configuration has {expected}")]
    SteerCountMismatch {
        config: &'static str,
        file: u8,
        expected: u8,
    },
    /// The frame tensor is not the `64 x 64 x 3` that `Policy::step` takes.
    #[error("frame shape {found:?} is not the {expected:?} this runtime feeds")]
    FrameShape { expected: [u16; 3], found: [u16; 3] },
    /// An io tensor lies outside the arena (cannot happen for a file that validated; checked
    /// anyway so that `step` needs no bounds checks of its own that could fail).
    #[error("io tensor {tensor} (bytes {start}..{end}) lies outside the {arena}-byte arena")]
    IoOutsideArena {
        tensor: u16,
        start: u64,
        end: u64,
        arena: u32,
    },
    /// The kernel path asked for is not in this build or not supported by this CPU (AVX2 on
    /// a CPU without it; ARM DSP off ARM). The policy keeps running `running`.
    #[error("kernel path {} is not available here (running {})", .requested.name(), .running.name())]
    KernelPathUnavailable {
        requested: KernelPath,
        running: KernelPath,
    },
}
