//! The band meshes of fsi-1 (`fsi1::obstacle_band_mesh`, `csm::interface_band_flags`): only
//! cells near the obstacle's boundary reach the interface level, the bar's interior stays at
//! the interior level, and the full-obstacle mesh is what `interior_level = level` gives.

use eulerfsi::ips::reference_solid::{turek_hron_bar, Disk, Union};
use eulerfsi::ips::ReferenceSolid;
use eulerfsi::problems::{csm, fsi1};

fn centre(v: &[[f64; 2]; 4]) -> [f64; 2] {
    [
        v.iter().map(|p| p[0]).sum::<f64>() / 4.0,
        v.iter().map(|p| p[1]).sum::<f64>() / 4.0,
    ]
}

#[test]
fn only_the_band_reaches_the_interface_level() {
    let (global, level, band, interior) = (1u8, 7u8, 1.0, 5u8);
    let full = fsi1::obstacle_mesh(global, level, band).unwrap();
    let banded = fsi1::obstacle_band_mesh(global, level, band, interior, None).unwrap();
    let same = fsi1::obstacle_band_mesh(global, level, band, level, None).unwrap();
    banded.check_invariants().unwrap();
    assert_eq!(
        same.n_active_cells(),
        full.n_active_cells(),
        "interior level = level is the full-obstacle mesh"
    );
    assert!(
        banded.n_active_cells() < full.n_active_cells(),
        "{} vs {}",
        banded.n_active_cells(),
        full.n_active_cells()
    );
    let bar = turek_hron_bar();
    let obstacle = Union(
        Box::new(turek_hron_bar()),
        Box::new(Disk {
            center: csm::CENTER,
            radius: csm::RADIUS,
        }),
    );
    // Diameter of the interface-level cells near the bar (coarse cells there are 0.1 wide).
    let h = 0.1 * 2f64.sqrt() / f64::from(1u32 << level);
    let (mut fine, mut deep) = (0, 0);
    for (i, c) in banded.cells().iter().enumerate() {
        let v = banded.cell_vertices(i);
        let d = obstacle.signed_distance(centre(&v));
        // Flagged from a parent (diameter 2h) one of whose samples came within `band·h + h`
        // of the boundary; refinement is by whole patches (four parents, diameter 4h), so a
        // child's centre is at most 4h from that sample.
        let hi = banded.cell_diameter(i);
        if c.level == level {
            fine += 1;
            assert!(
                d.abs() <= (band + 5.0) * hi * 1.01,
                "interface-level cell {i} at {:?}, d = {d:.5}",
                centre(&v)
            );
        }
        if d < -(band + 5.0) * h * 1.01 {
            deep += 1;
            assert!(c.level < level);
        }
        // Every cut cell of the bar is at the interface level.
        let inside = v.iter().filter(|&&p| bar.contains(p)).count();
        if inside > 0 && inside < 4 {
            assert_eq!(c.level, level, "cut cell {i} at {:?}", centre(&v));
        }
    }
    assert!(fine > 0 && deep > 0, "fine {fine}, deep {deep}");
}
