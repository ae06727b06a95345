//! The commands of the `posegauge` CLI, one module each (`eval`, `table`, `publish`, `listen`,
//! `demo`, `plot`, `doctor`, `monitor`, `bench`; `info` is [`crate::info`]): each holds the
//! command's clap arguments and its `run`, which turns them into the options of the library or the
//! engine module that does the work (`crate::table`, `crate::plot`, `crate::monitor`, …). `args`
//! holds the options several commands share and `failure` how a command's error maps to its exit
//! status. Imports go one way: commands → `args` → `failure`, `listen` → `plot` (its `.hgrm`
//! listing) → `eval` (the `Evaluator`), and nothing here imports `main`.

pub(crate) mod args;
pub(crate) mod bench;
#[cfg(feature = "bridge")]
pub(crate) mod bridge;
pub(crate) mod demo;
pub(crate) mod doctor;
pub(crate) mod eval;
pub(crate) mod failure;
pub(crate) mod listen;
pub(crate) mod monitor;
pub(crate) mod plot;
pub(crate) mod publish;
pub(crate) mod table;
