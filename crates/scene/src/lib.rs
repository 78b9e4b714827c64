//! syncscan-scene: the virtual world that simulated sensors measure and that reconstructions
//! are judged against.
//!
//! # Overview
//! - A [`Scene`] is a list of [`SceneObject`]s: a [`Shape`] (finite plane, box, sphere,
//!   cylinder with optional caps, or a [`TriangleMesh`] loaded with [`io::load_mesh`] from PLY
//!   or OBJ) at a pose `world_T_object`, with a [`Material`] (near-infrared albedo, so that dark
//!   surfaces drop out of range images, and an RGB colour for cameras). Surfaces that form one
//!   real object (a bottle's body and neck) share an *instance*; [`Scene::ground_truth`] lists
//!   the instances with class, pose and bounds.
//! - [`Scene::cast`] returns the closest [`Hit`] of a [`Ray`] (point, facing normal, cosine of
//!   incidence, material); [`Scene::occluded`] is the cheaper visibility test. Meshes are
//!   searched through a [`Bvh`] (binned SAH, see [`bvh`] for why it is our own); primitives are
//!   intersected analytically, so spheres and cylinders are exact, not tessellated.
//! - Ground truth for evaluation: [`SurfaceSampler`] draws area-uniform points with normals,
//!   and [`Scene::distance`] gives the nearest surface point to any point (model-to-truth and
//!   truth-to-model errors).
//! - [`Scene::builtin`] builds the named scenes of [`BUILTIN_SCENES`]: `object` (an object on a
//!   table, for the hand-guided sweep), `tabletop` (bottles and glasses, for recognition) and
//!   `workcell` (a cell with boxes, for exploration).
//!
//! The world frame is z-up in metres; geometry is f32 (see [`math`]).
//!
//! # Example
//! ```
//! use syncscan_scene::{Ray, Scene, SurfaceSampler, Vec3};
//! use rand::SeedableRng;
//!
//! let scene = Scene::builtin("tabletop")?;
//! // Look straight down onto the table from 1 m above it.
//! let hit = scene.cast(&Ray::new(Vec3::new(0.5, 0.3, 1.74), -Vec3::z()), 10.0).unwrap();
//! assert_eq!(scene.objects()[hit.object].name, "table");
//! assert!((hit.t - 1.0).abs() < 1e-4);
//!
//! // Ground truth: points on the bottles, each on the surface.
//! let bottles = SurfaceSampler::filtered(&scene, |k| scene.objects()[k].class == "bottle")?;
//! let mut rng = rand::rngs::StdRng::seed_from_u64(1);
//! for p in bottles.sample_n(100, &mut rng) {
//!     assert!(scene.distance(&p.point).unwrap().distance < 1e-4);
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! `examples/cast.rs` renders a depth image of a built-in scene as a PGM and prints the cast
//! rate; `benches/raycast.rs` measures rays per second on a 100k-triangle mesh.
#![deny(missing_docs)]

pub mod builtin;
pub mod bvh;
pub mod error;
pub mod io;
pub mod math;
pub mod mesh;
pub mod sample;
pub mod scene;
pub mod shape;

pub use builtin::{BUILTIN_SCENES, TABLE_HEIGHT};
pub use bvh::{Bvh, MeshHit};
pub use error::{MeshError, MeshLoadError, SceneError};
pub use math::{Aabb, Ray, Vec3};
pub use mesh::TriangleMesh;
pub use sample::{SurfacePoint, SurfaceSampler};
pub use scene::{GroundTruthObject, Hit, Material, Scene, SceneObject, SurfaceDistance};
pub use shape::{MeshShape, Shape};
