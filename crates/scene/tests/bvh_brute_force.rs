//! The BVH against brute force over all triangles: closest hit (`cast`), any hit (`occluded`)
//! and nearest point (`nearest`), on random rays and on the rays that break hierarchies: rays
//! parallel to the axes (zero direction components) lying exactly in the planes of grid
//! vertices and hence of node boxes, rays starting inside boxes and inside closed meshes, and
//! meshes with degenerate (dropped), sliver, duplicate and wildly different-sized triangles.
//!
//! The reference is the scalar two-sided Möller–Trumbore test (`t` in `(1e-6, t_max)`, `|det|
//! >= 1e-12`), which defines what a hit is; the BVH must find the same closest hit: the same
//! `t` within 1e-5 relative and the same triangle, or, when several triangles are hit at that
//! `t` (a ray through a shared edge or vertex), one of them.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use syncscan_scene::{Bvh, Ray, TriangleMesh, Vec3};

/// Scalar Möller–Trumbore: `(t, u, v)` with `t` in `(1e-6, t_max)`.
fn moller_trumbore(c: &[Vec3; 3], ray: &Ray, t_max: f32) -> Option<(f32, f32, f32)> {
    let (o, d) = (ray.origin, ray.dir);
    let e1 = c[1] - c[0];
    let e2 = c[2] - c[0];
    let px = d.y * e2.z - d.z * e2.y;
    let py = d.z * e2.x - d.x * e2.z;
    let pz = d.x * e2.y - d.y * e2.x;
    let det = e1.x * px + e1.y * py + e1.z * pz;
    if det.abs() < 1e-12 {
        return None;
    }
    let inv = 1.0 / det;
    let tx = o.x - c[0].x;
    let ty = o.y - c[0].y;
    let tz = o.z - c[0].z;
    let u = (tx * px + ty * py + tz * pz) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let qx = ty * e1.z - tz * e1.y;
    let qy = tz * e1.x - tx * e1.z;
    let qz = tx * e1.y - ty * e1.x;
    let v = (d.x * qx + d.y * qy + d.z * qz) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = (e2.x * qx + e2.y * qy + e2.z * qz) * inv;
    (t > 1e-6 && t < t_max).then_some((t, u, v))
}

/// Every triangle hit by `ray` within `t_max`: `(t, triangle)`.
fn all_hits(mesh: &TriangleMesh, ray: &Ray, t_max: f32) -> Vec<(f32, u32)> {
    (0..mesh.triangles().len())
        .filter_map(|k| moller_trumbore(&mesh.corners(k), ray, t_max).map(|(t, _, _)| (t, k as u32)))
        .collect()
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() <= 1e-5 * a.abs().max(b.abs()).max(1e-6)
}

#[derive(Default, Debug)]
struct Tally {
    rays: usize,
    hits: usize,
}

/// Checks `cast` and `occluded` for one ray against brute force.
fn check_ray(mesh: &TriangleMesh, bvh: &Bvh, ray: &Ray, t_max: f32, tally: &mut Tally) {
    let hits = all_hits(mesh, ray, t_max);
    let best = hits.iter().map(|h| h.0).fold(f32::INFINITY, f32::min);
    let got = bvh.cast(ray, t_max);
    match got {
        None => assert!(
            hits.is_empty(),
            "BVH misses, brute force hits {hits:?} for {ray:?} (t_max {t_max})"
        ),
        Some(h) => {
            assert!(
                !hits.is_empty(),
                "BVH hits {h:?}, brute force misses, for {ray:?} (t_max {t_max})"
            );
            assert!(close(h.t, best), "t {} vs brute force {best} for {ray:?}", h.t);
            // The BVH's triangle is hit by brute force at (nearly) the closest t.
            let own = hits.iter().find(|x| x.1 == h.triangle);
            assert!(
                own.is_some_and(|x| close(x.0, best)),
                "triangle {} (brute force {own:?}) is not a closest hit {hits:?} for {ray:?}",
                h.triangle
            );
            // The barycentrics locate the same point (on triangles that are not slivers, where
            // they are ill-conditioned).
            let [a, b, c] = mesh.corners(h.triangle as usize);
            let (e1, e2) = (b - a, c - a);
            if e1.cross(&e2).norm() > 1e-3 * e1.norm() * e2.norm() {
                let p = a + e1 * h.u + e2 * h.v;
                let q = ray.at(h.t);
                assert!((p - q).norm() <= 1e-4 * (1.0 + q.norm()), "{p:?} vs {q:?} for {h:?}");
            }
            tally.hits += 1;
        }
    }
    assert_eq!(
        bvh.occluded(ray, t_max),
        !hits.is_empty(),
        "occluded for {ray:?} (t_max {t_max})"
    );
    tally.rays += 1;
}

fn rand_vec(rng: &mut StdRng, lo: f32, hi: f32) -> Vec3 {
    Vec3::new(
        rng.random_range(lo..hi),
        rng.random_range(lo..hi),
        rng.random_range(lo..hi),
    )
}

/// A random `t_max`: infinite, or somewhere around the scene's scale.
fn rand_t_max(rng: &mut StdRng) -> f32 {
    if rng.random_bool(0.7) {
        f32::INFINITY
    } else {
        rng.random_range(0.05..4.0)
    }
}

#[test]
fn random_rays_on_a_closed_object_from_outside_and_inside() {
    let mesh = TriangleMesh::blob(1.0, 3, 0.3, 3);
    let bvh = Bvh::build(&mesh);
    let mut rng = StdRng::seed_from_u64(10);
    let mut tally = Tally::default();
    for k in 0..3000 {
        // A third of the rays start inside the object (inside the root box and inside many
        // child boxes); the others outside, aimed at it.
        let o = if k % 3 == 0 {
            rand_vec(&mut rng, -0.5, 0.5)
        } else {
            rand_vec(&mut rng, -3.0, 3.0)
        };
        let dir = rand_vec(&mut rng, -1.0, 1.0) - o * rng.random_range(0.0..1.0f32);
        let t_max = rand_t_max(&mut rng);
        check_ray(&mesh, &bvh, &Ray::new(o, dir), t_max, &mut tally);
    }
    assert!(tally.hits > 1500, "{tally:?}");
}

#[test]
fn axis_parallel_rays_in_the_planes_of_grid_vertices() {
    // A terrain's vertices lie on a grid, so node boxes have faces on the grid planes; rays
    // along the axes through grid coordinates lie exactly in those faces, and rays straight
    // down through grid points hit vertices and edges shared by up to six triangles.
    let n = 41u32;
    let size = 2.0f32;
    let mesh = TriangleMesh::terrain(n, size, 0.3, 4);
    let bvh = Bvh::build(&mesh);
    let grid = |i: u32| (i as f32 / (n - 1) as f32 - 0.5) * size;
    let mut rng = StdRng::seed_from_u64(11);
    let mut tally = Tally::default();
    for _ in 0..1500 {
        let (gx, gy) = (grid(rng.random_range(0..n)), grid(rng.random_range(0..n)));
        let fy = rng.random_range(-1.1..1.1f32);
        let z = rng.random_range(-0.4..0.4f32);
        let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let (o, d) = match rng.random_range(0..5) {
            // Straight down (or up from below) through a grid point.
            0 => (Vec3::new(gx, gy, 2.0 * sign), Vec3::new(0.0, 0.0, -sign)),
            // Down through a point on a grid line.
            1 => (Vec3::new(gx, fy, 2.0), -Vec3::z()),
            // Horizontal along y, in the plane x = grid line, at a height through the terrain.
            2 => (Vec3::new(gx, -1.5 * sign, z), Vec3::new(0.0, sign, 0.0)),
            // Horizontal along x in the plane y = grid line.
            3 => (Vec3::new(-1.5 * sign, gy, z), Vec3::new(sign, 0.0, 0.0)),
            // Slanted within the plane x = grid line (one zero component).
            _ => (
                Vec3::new(gx, fy, 1.0),
                Vec3::new(0.0, rng.random_range(-1.0..1.0), -1.0),
            ),
        };
        let t_max = rand_t_max(&mut rng);
        check_ray(&mesh, &bvh, &Ray::new(o, d), t_max, &mut tally);
    }
    assert!(tally.hits > 700, "{tally:?}");
    // Signed zeros: -0.0 components select the other entry plane.
    let mut hits = 0;
    for _ in 0..300 {
        let o = Vec3::new(grid(rng.random_range(0..n)), grid(rng.random_range(0..n)), 1.0);
        let ray = Ray {
            origin: o,
            dir: Vec3::new(-0.0, -0.0, -1.0),
        };
        check_ray(&mesh, &bvh, &ray, f32::INFINITY, &mut tally);
        hits += bvh.cast(&ray, f32::INFINITY).is_some() as usize;
    }
    assert!(hits > 250, "{hits}");
}

#[test]
fn rays_starting_inside_boxes_of_a_terrain() {
    // Origins between the terrain's lowest and highest points: inside the root box and inside
    // boxes all the way down, looking in every direction (many nearly horizontal).
    let mesh = TriangleMesh::terrain(60, 2.0, 0.3, 5);
    let bvh = Bvh::build(&mesh);
    let b = bvh.bounds();
    let mut rng = StdRng::seed_from_u64(12);
    let mut tally = Tally::default();
    for _ in 0..1500 {
        let o = Vec3::new(
            rng.random_range(b.min.x..b.max.x),
            rng.random_range(b.min.y..b.max.y),
            rng.random_range(b.min.z..b.max.z),
        );
        let mut d = rand_vec(&mut rng, -1.0, 1.0);
        if rng.random_bool(0.3) {
            d.z *= 1e-3;
        }
        let t_max = rand_t_max(&mut rng);
        check_ray(&mesh, &bvh, &Ray::new(o, d), t_max, &mut tally);
    }
    assert!(tally.hits > 700, "{tally:?}");
}

/// A soup of triangles: zero-area ones (collinear or repeated corners, dropped by
/// `TriangleMesh::new`), slivers, exact duplicates, tiny and huge ones.
fn nasty_mesh(rng: &mut StdRng) -> (TriangleMesh, usize) {
    let mut v = Vec::new();
    let mut t = Vec::new();
    let mut push = |v: &mut Vec<Vec3>, c: [Vec3; 3]| {
        let k = v.len() as u32;
        v.extend(c);
        t.push([k, k + 1, k + 2]);
    };
    let mut degenerate = 0;
    for i in 0..600 {
        let a = rand_vec(rng, -1.0, 1.0);
        let e = rand_vec(rng, -0.3, 0.3);
        let f = rand_vec(rng, -0.3, 0.3);
        match i % 6 {
            // Zero area: a repeated corner (dropped), and collinear corners (dropped, or kept
            // as a sliver of rounding-error area).
            0 => {
                push(&mut v, [a, a, a + f]);
                push(&mut v, [a, a + e, a + e * 2.0]);
                degenerate += 1;
            }
            // A sliver: nearly collinear corners.
            1 => push(&mut v, [a, a + e, a + e * 0.5 + f * 1e-4]),
            // A duplicate pair.
            2 => {
                push(&mut v, [a, a + e, a + f]);
                push(&mut v, [a, a + e, a + f]);
            }
            // Tiny.
            3 => push(&mut v, [a, a + e * 1e-3, a + f * 1e-3]),
            // Huge, spanning the whole soup.
            4 if i % 60 == 4 => push(&mut v, [a * 3.0, a * 3.0 + e * 10.0, a * 3.0 + f * 10.0]),
            _ => push(&mut v, [a, a + e, a + f]),
        }
    }
    let requested = t.len();
    let mesh = TriangleMesh::new(v, t).expect("a valid soup");
    let kept = mesh.triangles().len();
    assert!(
        kept <= requested - degenerate && kept >= requested - 2 * degenerate,
        "{kept} of {requested}"
    );
    (mesh, degenerate)
}

#[test]
fn degenerate_sliver_duplicate_and_mixed_size_triangles() {
    let mut rng = StdRng::seed_from_u64(13);
    let (mesh, degenerate) = nasty_mesh(&mut rng);
    assert!(degenerate >= 100);
    let bvh = Bvh::build(&mesh);
    let mut tally = Tally::default();
    for k in 0..2000 {
        let o = rand_vec(&mut rng, -2.0, 2.0);
        // Aim at a random corner half of the time (rays through vertices of slivers).
        let d = if k % 2 == 0 {
            let tri = rng.random_range(0..mesh.triangles().len());
            mesh.corners(tri)[rng.random_range(0..3)] - o
        } else {
            rand_vec(&mut rng, -1.0, 1.0)
        };
        let mut d = d;
        if k % 7 == 0 {
            d[rng.random_range(0..3)] = 0.0;
        }
        let t_max = rand_t_max(&mut rng);
        check_ray(&mesh, &bvh, &Ray::new(o, d), t_max, &mut tally);
    }
    assert!(tally.hits > 800, "{tally:?}");
}

#[test]
fn nearest_matches_brute_force() {
    let mut rng = StdRng::seed_from_u64(14);
    let (soup, _) = nasty_mesh(&mut rng);
    for mesh in [
        TriangleMesh::terrain(50, 2.0, 0.3, 6),
        TriangleMesh::blob(1.0, 2, 0.3, 7),
        soup,
    ] {
        let bvh = Bvh::build(&mesh);
        for _ in 0..300 {
            let p = rand_vec(&mut rng, -2.0, 2.0);
            let max_dist = if rng.random_bool(0.5) {
                f32::INFINITY
            } else {
                rng.random_range(0.01..1.0)
            };
            // Brute force over all triangles, with the closest-point routine's textbook
            // definition: minimize over the triangle's barycentric parameterisation.
            let brute = (0..mesh.triangles().len())
                .map(|k| (closest_point_distance(&mesh.corners(k), &p), k as u32))
                .fold((f32::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a });
            match bvh.nearest(&p, max_dist) {
                Some((d, q, tri)) => {
                    assert!(brute.0 <= max_dist * (1.0 + 1e-5), "found {d} beyond max {max_dist}");
                    assert!((d - brute.0).abs() <= 1e-5 * (1.0 + brute.0), "{d} vs {brute:?}");
                    assert!(((q - p).norm() - d).abs() <= 1e-5, "point and distance disagree");
                    let own = closest_point_distance(&mesh.corners(tri as usize), &p);
                    assert!(
                        (own - d).abs() <= 1e-5 * (1.0 + d),
                        "triangle {tri} is at {own}, not {d}"
                    );
                }
                None => assert!(brute.0 > max_dist * (1.0 - 1e-5), "missed {brute:?} within {max_dist}"),
            }
        }
    }
}

/// Distance from `p` to triangle `c`, by projecting onto the plane and, outside the
/// triangle, onto the three edges (independent of the library's Ericson routine).
fn closest_point_distance(c: &[Vec3; 3], p: &Vec3) -> f32 {
    let seg = |a: &Vec3, b: &Vec3| {
        let ab = b - a;
        let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
        (a + ab * t - p).norm()
    };
    let edges = seg(&c[0], &c[1]).min(seg(&c[1], &c[2])).min(seg(&c[2], &c[0]));
    let n = (c[1] - c[0]).cross(&(c[2] - c[0]));
    let nn = n.norm_squared();
    if nn == 0.0 {
        return edges;
    }
    let q = p - n * ((p - c[0]).dot(&n) / nn);
    // Inside when q is on the inner side of all three edges.
    let inside = (0..3).all(|i| {
        let (a, b) = (c[i], c[(i + 1) % 3]);
        (b - a).cross(&(q - a)).dot(&n) >= 0.0
    });
    if inside {
        (q - p).norm().min(edges)
    } else {
        edges
    }
}
