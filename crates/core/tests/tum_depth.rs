//! A real TUM RGB-D depth image (Kinect, fr1/xyz) mapped through the pinhole model: every valid
//! pixel becomes a point whose z is depth / 5000 and whose projection is the pixel again.

use syncscan_core::range::{map_to_sensor, RangeImage, RangeModel};

/// Reads a 16-bit grey PNG into (width, height, values).
fn read_png16(path: &std::path::Path) -> (u32, u32, Vec<u16>) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let decoder = png::Decoder::new(std::io::BufReader::new(file));
    let mut reader = decoder.read_info().expect("png header");
    let mut buf = vec![0; reader.output_buffer_size().expect("size")];
    let info = reader.next_frame(&mut buf).expect("png frame");
    assert_eq!(info.bit_depth, png::BitDepth::Sixteen, "TUM depth is 16-bit");
    assert_eq!(info.color_type, png::ColorType::Grayscale);
    let values = buf[..info.buffer_size()]
        .chunks_exact(2)
        .map(|b| u16::from_be_bytes([b[0], b[1]]))
        .collect();
    (info.width, info.height, values)
}

#[test]
fn tum_depth_png_maps_to_points_with_z_equal_depth_over_5000() {
    // TUM RGB-D frames came to the team by a GPL repository: outside this one (SYNCSCAN_TEST_DATA).
    let Some(path) = syncscan_testdata::path("tum/rgbd_dataset_freiburg1_xyz/depth/1305031102.160407.png") else {
        return;
    };
    let (w, h, raw) = read_png16(&path);
    assert_eq!((w, h), (640, 480));
    let depth: Vec<f32> = raw.iter().map(|&v| v as f32 / 5000.0).collect();
    let image = RangeImage::from_vec(h, w, depth).expect("grid");
    let (fx, fy, cx, cy) = (517.306408, 516.469215, 318.643040, 255.313989);
    let model = RangeModel::Pinhole {
        fx,
        fy,
        cx,
        cy,
        z_depth: true,
    };
    let mut points = vec![[0.0f32; 3]; (w * h) as usize];
    let n = map_to_sensor(&model, image.view(), &mut points).expect("maps");

    let valid: Vec<(usize, u16)> = raw.iter().copied().enumerate().filter(|&(_, v)| v != 0).collect();
    assert_eq!(n, valid.len());
    assert!(n > 200_000, "a real Kinect frame has most pixels valid, got {n}");
    for (p, &(k, v)) in points[..n].iter().zip(&valid) {
        let (i, j) = ((k / w as usize) as f64, (k % w as usize) as f64);
        let z = v as f64 / 5000.0;
        assert!((p[2] as f64 - z).abs() < 1e-6, "z {} vs {z}", p[2]);
        let x = (j - cx) * z / fx;
        let y = (i - cy) * z / fy;
        assert!((p[0] as f64 - x).abs() < 1e-5 && (p[1] as f64 - y).abs() < 1e-5);
    }
    // The scene is a desk at roughly 0.5 to 3 m.
    let mean_z = points[..n].iter().map(|p| p[2] as f64).sum::<f64>() / n as f64;
    assert!((0.5..3.0).contains(&mean_z), "mean depth {mean_z}");
}
