//! Named built-in scenes, reachable by [`Scene::builtin`]: `object` (an object on a table, for
//! the hand-guided sweep), `tabletop` (bottles and glasses on a table, for object recognition)
//! and `workcell` (a robot work cell with boxes, for exploration).

use nalgebra::{UnitQuaternion, Vector3};
use syncscan_core::Pose;

use crate::error::SceneError;
use crate::mesh::TriangleMesh;
use crate::scene::{Material, Scene};
use crate::shape::Shape;

/// The names [`Scene::builtin`] knows.
pub const BUILTIN_SCENES: &[&str] = &["object", "tabletop", "workcell"];

/// Height of the table top surface in the built-in scenes, metres.
pub const TABLE_HEIGHT: f64 = 0.74;

fn at(x: f64, y: f64, z: f64) -> Pose {
    Pose::new(Vector3::new(x, y, z), UnitQuaternion::identity())
}

fn floor_and_table(s: &mut Scene) -> Result<(), SceneError> {
    s.add(
        "floor",
        "floor",
        Shape::Plane {
            half_x: 2.0,
            half_y: 2.0,
        },
        at(0.0, 0.0, 0.0),
        Material::new(0.35, [110, 100, 90]),
    )?;
    s.add(
        "table",
        "table",
        Shape::Cuboid {
            half: Vector3::new(0.6, 0.4, 0.02),
        },
        at(0.0, 0.0, TABLE_HEIGHT - 0.02),
        Material::new(0.6, [190, 150, 100]),
    )?;
    Ok(())
}

impl Scene {
    /// The built-in scene called `name` (one of [`BUILTIN_SCENES`]).
    pub fn builtin(name: &str) -> Result<Scene, SceneError> {
        match name {
            "object" => object(),
            "tabletop" => tabletop(),
            "workcell" => workcell(),
            _ => Err(SceneError::UnknownBuiltin {
                name: name.to_string(),
                known: BUILTIN_SCENES.join(", "),
            }),
        }
    }

    /// The names of the built-in scenes.
    pub fn builtin_names() -> &'static [&'static str] {
        BUILTIN_SCENES
    }
}

/// A lumpy object (a 20,480-triangle mesh, about 25 cm across) on a table, centred above the
/// world origin, next to a small dark box (which mostly drops out of range images).
fn object() -> Result<Scene, SceneError> {
    let mut s = Scene::new();
    floor_and_table(&mut s)?;
    let blob = TriangleMesh::blob(0.1, 5, 0.25, 42);
    let lift = -blob.bounds().min.z as f64;
    s.add(
        "blob",
        "blob",
        Shape::mesh(blob),
        at(0.0, 0.0, TABLE_HEIGHT + lift),
        Material::new(0.7, [200, 200, 210]),
    )?;
    s.add(
        "dark_box",
        "box",
        Shape::Cuboid {
            half: Vector3::new(0.04, 0.04, 0.03),
        },
        at(0.25, 0.15, TABLE_HEIGHT + 0.03),
        Material::new(0.04, [20, 20, 25]),
    )?;
    Ok(s)
}

/// Three bottles (body and neck cylinders; one dark brown) and two open glasses on a table.
fn tabletop() -> Result<Scene, SceneError> {
    let mut s = Scene::new();
    floor_and_table(&mut s)?;
    let bottles: [(&str, f64, f64, Material); 3] = [
        ("bottle_1", -0.2, 0.1, Material::new(0.45, [40, 140, 60])),
        ("bottle_2", 0.05, -0.12, Material::new(0.55, [170, 190, 200])),
        ("bottle_3", 0.25, 0.15, Material::new(0.08, [70, 40, 20])),
    ];
    for (name, x, y, m) in bottles {
        let (r, hh) = (0.035, 0.10);
        s.add_part(
            &format!("{name}_body"),
            name,
            "bottle",
            Shape::cylinder(r, hh as f32),
            at(x, y, TABLE_HEIGHT + hh),
            m,
        )?;
        s.add_part(
            &format!("{name}_neck"),
            name,
            "bottle",
            Shape::cylinder(0.013, 0.035),
            at(x, y, TABLE_HEIGHT + 2.0 * hh + 0.035),
            m,
        )?;
    }
    for (name, x, y) in [("glass_1", -0.05, 0.18), ("glass_2", 0.3, -0.1)] {
        s.add(
            name,
            "glass",
            Shape::Cylinder {
                radius: 0.04,
                half_height: 0.05,
                top_cap: false,
                bottom_cap: true,
            },
            at(x, y, TABLE_HEIGHT + 0.05),
            Material::new(0.3, [200, 220, 230]),
        )?;
    }
    Ok(s)
}

/// A 4 x 4 m cell with two walls, a table, boxes, a sphere and a drum.
fn workcell() -> Result<Scene, SceneError> {
    let mut s = Scene::new();
    floor_and_table(&mut s)?;
    let wall = |x: f64, y: f64, yaw: f64| {
        Pose::new(
            Vector3::new(x, y, 1.0),
            UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, yaw),
        )
    };
    let plane = Shape::Plane {
        half_x: 2.0,
        half_y: 1.0,
    };
    s.add(
        "wall_north",
        "wall",
        plane.clone(),
        wall(0.0, 2.0, 0.0),
        Material::grey(0.7),
    )?;
    s.add(
        "wall_east",
        "wall",
        plane,
        wall(2.0, 0.0, std::f64::consts::FRAC_PI_2),
        Material::grey(0.7),
    )?;
    for (k, (x, y, hx, hy, hz)) in [
        (-1.2, 1.2, 0.3, 0.25, 0.4),
        (1.2, -1.1, 0.2, 0.4, 0.3),
        (1.3, 1.3, 0.25, 0.25, 0.6),
    ]
    .into_iter()
    .enumerate()
    {
        s.add(
            &format!("box_{}", k + 1),
            "box",
            Shape::Cuboid {
                half: Vector3::new(hx, hy, hz),
            },
            at(x, y, hz as f64),
            Material::new(0.5, [150, 120, 80]),
        )?;
    }
    s.add(
        "ball",
        "sphere",
        Shape::Sphere { radius: 0.15 },
        at(-0.3, 0.2, TABLE_HEIGHT + 0.15),
        Material::new(0.8, [220, 40, 40]),
    )?;
    s.add(
        "drum",
        "cylinder",
        Shape::cylinder(0.3, 0.45),
        at(-1.3, -1.2, 0.45),
        Material::new(0.4, [40, 60, 160]),
    )?;
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Ray, Vec3};

    #[test]
    fn every_builtin_builds_and_lists_ground_truth() {
        for name in Scene::builtin_names() {
            let s = Scene::builtin(name).unwrap();
            assert!(s.objects().len() >= 3, "{name}");
            assert!(!s.ground_truth().is_empty());
        }
        let t = Scene::builtin("tabletop").unwrap();
        let gt = t.ground_truth();
        assert_eq!(gt.iter().filter(|g| g.class == "bottle").count(), 3);
        assert_eq!(gt.iter().filter(|g| g.class == "glass").count(), 2);
        let b1 = gt.iter().find(|g| g.instance == "bottle_1").unwrap();
        assert_eq!(b1.parts.len(), 2);
        assert!(matches!(Scene::builtin("nope"), Err(SceneError::UnknownBuiltin { .. })));
    }

    #[test]
    fn the_object_stands_on_the_table() {
        let s = Scene::builtin("object").unwrap();
        let blob = s.object("blob").unwrap();
        assert!((blob.bounds().min.z as f64 - TABLE_HEIGHT).abs() < 1e-4);
        // Straight down above the origin: the blob's top, not the table.
        let h = s.cast(&Ray::new(Vec3::new(0.0, 0.0, 2.0), -Vec3::z()), 10.0).unwrap();
        assert_eq!(s.objects()[h.object].name, "blob");
    }
}
