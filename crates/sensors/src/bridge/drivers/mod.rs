//! The driver registry: every driver the protocol bridge can host, by name.
//!
//! Each driver is one file in this folder exporting `pub const ENTRY: DriverEntry` (its name,
//! a summary and its constructor). Adding a sensor is that file plus one line in the
//! `registry!` list below, which both declares the module and puts its entry in [`REGISTRY`].

use super::driver::{Driver, DriverArgs, DriverEntry, DriverError};

macro_rules! registry {
    ($($module:ident),* $(,)?) => {
        $(pub mod $module;)*
        /// Every driver, in registration order.
        pub const REGISTRY: &[DriverEntry] = &[$($module::ENTRY),*];
    };
}

registry! {
    sim_lsp,
    sim_lrs,
    sim_stereo,
    sim_tof,
    sim_rgb,
    sim_tracker,
    sim_robot,
    natnet,
    ouster,
    vlp16,
    dtrack,
    sick_lms,
    sick_cola,
}

/// The entry named `name`.
pub fn find(name: &str) -> Option<&'static DriverEntry> {
    REGISTRY.iter().find(|e| e.name == name)
}

/// Builds the driver named `name`.
pub fn create(name: &str, args: &DriverArgs<'_>) -> Result<Box<dyn Driver>, DriverError> {
    let entry = find(name).ok_or_else(|| DriverError::Unknown {
        name: name.to_string(),
        known: REGISTRY.iter().map(|e| e.name).collect::<Vec<_>>().join(", "),
    })?;
    (entry.create)(args)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_unknown_names_fail_with_the_list() {
        let mut names: Vec<&str> = REGISTRY.iter().map(|e| e.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), REGISTRY.len());
        let args = DriverArgs {
            id: 1,
            params: &serde_json::Value::Null,
            world: None,
        };
        match create("nope", &args) {
            Err(DriverError::Unknown { known, .. }) => assert!(known.contains("sim_lsp")),
            other => panic!("{:?}", other.err()),
        }
        // Simulated drivers need a world.
        assert!(matches!(create("sim_lsp", &args), Err(DriverError::NeedsWorld(_))));
    }
}
