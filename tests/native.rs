//! The native stack is real: PCL filters clouds and estimates normals, OpenCV counts changed
//! pixels (libtorch: crates/nets/tests/native.rs).

use pushgrasp::perception::change::ChangeTest;
use pushgrasp::perception::cloud::Cloud;

fn plane(n: usize, spacing: f32) -> Cloud {
    let mut points = Vec::with_capacity(n * n);
    for i in 0..n {
        for j in 0..n {
            points.push([i as f32 * spacing - 0.5, j as f32 * spacing, 0.01]);
        }
    }
    Cloud::from_points(points)
}

#[test]
fn pcl_voxel_filter_and_normals_on_a_plane() {
    let cloud = plane(100, 0.001); // 10 × 10 cm at 1 mm
    let down = cloud.voxel_filter(0.005).unwrap();
    assert!(
        (380..=480).contains(&down.points.len()),
        "{} voxels",
        down.points.len()
    );
    assert!(down.points.iter().all(|p| (p[2] - 0.01).abs() < 1e-6));
    let up = down.normals(0.012, [-0.45, 0.05, 0.6], 2).unwrap();
    assert_eq!(up.normals.len(), down.points.len());
    for n in &up.normals {
        assert!(n[2] > 0.999, "normal {n:?} not toward the camera above");
    }
    let below = down.normals(0.012, [-0.45, 0.05, -0.6], 2).unwrap();
    assert!(
        below.normals.iter().all(|n| n[2] < -0.999),
        "normals not flipped toward the viewpoint"
    );
    assert!(up.curvature.iter().all(|c| c.abs() < 1e-4));
    let bad = Cloud::from_points(vec![[0.0, 0.0, f32::INFINITY]]);
    // Non-finite points are not points: skipped, never passed to PCL.
    assert!(bad.voxel_filter(0.01).unwrap().is_empty());
    assert!(bad.normals(0.01, [0.0; 3], 1).unwrap().normals.is_empty());
    assert!(cloud.voxel_filter(0.0).is_err());
}

#[test]
fn radius_normals_do_not_depend_on_the_thread_count() {
    // A dome (curved, so every normal differs) of 2000 points, plus isolated points that
    // have too few neighbours: the split across threads must change neither.
    let mut points = Vec::new();
    for i in 0..40 {
        for j in 0..50 {
            let (u, v) = (i as f32 * 0.002 - 0.04, j as f32 * 0.002 - 0.05);
            points.push([u, v, 0.1 - (u * u + v * v) * 4.0]);
        }
    }
    points.extend((0..7).map(|k| [0.5 + k as f32 * 0.1, 0.3, 0.0]));
    let cloud = Cloud::from_points(points);
    let bits = |threads| {
        let n = cloud.normals(0.006, [0.0, 0.0, 1.0], threads).unwrap();
        assert_eq!(n.normals.len(), cloud.points.len());
        n.normals
            .iter()
            .flatten()
            .chain(&n.curvature)
            .map(|x| x.to_bits())
            .collect::<Vec<u32>>()
    };
    let one = bits(1);
    assert_eq!(one, bits(2));
    assert_eq!(one, bits(3));
    let n = cloud.normals(0.006, [0.0, 0.0, 1.0], 2).unwrap();
    assert!(
        n.normals[..2000].iter().all(|v| v[2] > 0.5),
        "dome normals face the viewpoint"
    );
    assert!(
        n.normals[2000..].iter().all(|v| v[0].is_nan()),
        "a lone point has no normal"
    );
}

#[test]
fn opencv_counts_changed_pixels_within_thresholds() {
    let (rows, cols) = (224, 224);
    let before = vec![0.02f32; rows * cols];
    let test = ChangeTest::default();
    let with_block = |delta: f32, size: usize| {
        let mut after = before.clone();
        for r in 50..50 + size {
            for c in 80..80 + size {
                after[r * cols + c] += delta;
            }
        }
        after
    };
    let moved = test
        .compare(&before, &with_block(0.05, 20), rows, cols)
        .unwrap();
    assert_eq!(moved.changed_pixels, 400);
    assert!(moved.changed);
    let small = test
        .compare(&before, &with_block(0.05, 17), rows, cols)
        .unwrap();
    assert_eq!(small.changed_pixels, 289);
    assert!(!small.changed, "289 px is not more than 300");
    assert_eq!(
        test.compare(&before, &with_block(0.005, 20), rows, cols)
            .unwrap()
            .changed_pixels,
        0
    );
    assert_eq!(
        test.compare(&before, &with_block(0.5, 20), rows, cols)
            .unwrap()
            .changed_pixels,
        0
    );
    let mask = test
        .mask(&before, &with_block(0.05, 20), rows, cols)
        .unwrap();
    assert_eq!(mask.iter().filter(|&&m| m == 255).count(), 400);
    assert_eq!(mask.iter().filter(|&&m| m == 0).count(), rows * cols - 400);
    assert!(test.compare(&before, &before[1..], rows, cols).is_err());
}
