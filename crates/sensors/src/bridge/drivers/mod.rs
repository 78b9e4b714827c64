//! The driver registry: every driver the protocol bridge can host, by name.
//!
//! Each driver is one file in this folder exporting `pub const ENTRY: DriverEntry` (its name,
//! a summary and its constructor). Adding a sensor is that file plus one line in the
//! `registry!` list below, which both declares the module and puts its entry in [`REGISTRY`].
//! A renamed driver keeps its former name as an alias entry (`vlp16` for `velodyne`).

use super::driver::{Driver, DriverArgs, DriverEntry, DriverError};

macro_rules! registry {
    ($($module:ident),* $(,)?; aliases: $($alias:path),* $(,)?) => {
        $(pub mod $module;)*
        /// Every driver, in registration order, then the aliases (former names).
        pub const REGISTRY: &[DriverEntry] = &[$($module::ENTRY,)* $($alias),*];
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
    velodyne,
    dtrack,
    sick_lms,
    sick_cola,
    rosbag;
    aliases: velodyne::VLP16_ALIAS,
}

/// The entry named `name`. Registry names are snake case (`sick_lms`); the command line's
/// kebab case (`sick-lms`, as in `syncscan decode sick-lms`) names the same driver.
pub fn find(name: &str) -> Option<&'static DriverEntry> {
    let same = |e: &&DriverEntry| {
        e.name.len() == name.len()
            && e.name
                .bytes()
                .zip(name.bytes())
                .all(|(a, b)| a == b || (a == b'_' && b == b'-'))
    };
    REGISTRY.iter().find(same)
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
            prefix: None,
        };
        match create("nope", &args) {
            Err(DriverError::Unknown { known, .. }) => assert!(known.contains("sim_lsp")),
            other => panic!("{:?}", other.err()),
        }
        // Simulated drivers need a world.
        assert!(matches!(create("sim_lsp", &args), Err(DriverError::NeedsWorld(_))));
    }

    #[test]
    fn kebab_case_names_the_same_driver() {
        assert_eq!(find("sick-lms").map(|e| e.name), Some("sick_lms"));
        assert_eq!(find("sim-lsp").map(|e| e.name), Some("sim_lsp"));
        assert!(find("sick_lm").is_none());
        assert!(find("sick lms").is_none());
    }
}
