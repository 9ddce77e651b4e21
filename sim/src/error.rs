//! Errors of the simulator. Every variant caused by the user's input names the file (and the key
//! where there is one) and says what was expected; the CLI maps those to exit code 2.
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A scenario file or `--set` override that does not fit the schema.
    #[error("{file}: key `{key}`: {msg}")]
    Scenario { file: PathBuf, key: String, msg: String },
    /// A file that cannot be read or parsed (scenario, MJCF scene, recorded path).
    #[error("{file}: {msg}")]
    Input { file: PathBuf, msg: String },
    /// The MJCF scene loads but lacks an element the simulator needs.
    #[error("{file}: {msg}")]
    Model { file: PathBuf, msg: String },
    /// The renderer could not start or draw (no graphics adapter, device lost).
    #[error("camera rendering failed: {msg}")]
    Render { msg: String },
    /// The run's recording could not be written.
    #[error("recording: {msg}")]
    Record { msg: String },
    /// The simulation itself failed (diverged physics).
    #[error("simulation failed at t = {time_s:.3} s: {msg}")]
    Simulation { time_s: f64, msg: String },
}

impl Error {
    /// True when the error is the user's input, not a failure of the run.
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, Error::Simulation { .. } | Error::Render { .. } | Error::Record { .. })
    }
}

pub type Result<T> = std::result::Result<T, Error>;
