//! YAML files read into typed values: the configuration and the extrinsics file. Any error
//! names the file, the key path and what was expected, so a typo never falls back silently.

use std::path::{Path, PathBuf};
/// What went wrong reading a configuration or extrinsics file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The YAML file.
        file: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The YAML did not parse or a key had the wrong type / was unknown.
    #[error("{file}: at `{key}`: {message}")]
    Parse {
        /// The YAML file.
        file: PathBuf,
        /// Path of the offending key, e.g. `arms[0].gripper.max_opening`.
        key: String,
        /// The parser's message, with the line and column where it has them.
        message: String,
    },
    /// The YAML parsed but a value is out of its allowed range.
    #[error("{file}: at `{key}`: expected {expected}, got {got}")]
    Invalid {
        /// The YAML file, or `(command line)` for an option that overrides one.
        file: PathBuf,
        /// Path of the key (or the option's name).
        key: String,
        /// What the value must be.
        expected: String,
        /// What it was.
        got: String,
    },
}

impl ConfigError {
    /// The value at `key` in `file` is not what was `expected`.
    pub fn invalid(
        file: impl Into<PathBuf>,
        key: impl Into<String>,
        expected: &str,
        got: impl std::fmt::Display,
    ) -> ConfigError {
        ConfigError::Invalid {
            file: file.into(),
            key: key.into(),
            expected: expected.into(),
            got: got.to_string(),
        }
    }
}

/// A path named in a YAML file, resolved against `dir`, the file's folder, unless absolute.
pub fn resolve_path(dir: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_owned()
    } else {
        dir.join(p)
    }
}

/// Parse a YAML file into `T`, reporting the key path of the first error.
pub fn load_yaml<T: serde::de::DeserializeOwned>(file: &Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(file).map_err(|source| ConfigError::Io {
        file: file.to_owned(),
        source,
    })?;
    parse_yaml(&text, file)
}

/// Parse YAML text into `T`; `file` is only used in error messages.
pub fn parse_yaml<T: serde::de::DeserializeOwned>(text: &str, file: &Path) -> Result<T, ConfigError> {
    let de = serde_yaml::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        let inner = e.into_inner();
        let mut message = inner.to_string();
        if let Some(loc) = inner.location() {
            message = format!("{message} (line {}, column {})", loc.line(), loc.column());
        }
        ConfigError::Parse {
            file: file.to_owned(),
            key: if key.is_empty() { ".".into() } else { key },
            message,
        }
    })
}
