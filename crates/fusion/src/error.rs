//! Errors of configuration, shared by the track, the fuser and calibration. Runtime failures of
//! single frames are not errors: the [`Fuser`](crate::Fuser) counts them by
//! [`DropReason`](crate::DropReason).

/// A configuration that cannot be used; returned once, by constructors, never on the hot path.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// A bound that must be positive is not.
    #[error("{what} must be positive, got {value}")]
    NotPositive {
        /// Which setting.
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// The fuser was given no pose source.
    #[error("the fuser needs at least one pose source")]
    NoPoseSource,
    /// Two pose sources name the same pose sensor.
    #[error("pose sensor {sensor_id} is listed twice")]
    DuplicatePoseSource {
        /// The repeated id.
        sensor_id: u32,
    },
    /// The range model is unusable.
    #[error("range model: {0}")]
    Model(#[from] syncscan_core::MappingError),
}
