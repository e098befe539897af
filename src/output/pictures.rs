//! Pictures of Fully Eulerian solutions: the mesh coloured by the domain affiliation of the
//! Initial Point Set (solid, fluid, cut cells), a scalar per cell (e.g. `|v|`), and the current
//! interface drawn on top.

use super::fields::cell_quads;
use super::plot::{write_mesh_picture, MeshPicture};
use crate::error::Result;
use crate::fe::locate::PointLocator;
use crate::fe::{DofHandler, N_NODES};
use crate::ips::affiliation::{passes_det_guard, point_ips_state};
use crate::ips::ReferenceSolid;
use crate::mesh::QuadMesh;
use std::path::Path;

/// Colour of fluid cells.
pub const FLUID: [u8; 3] = [198, 219, 239];
/// Colour of solid cells.
pub const SOLID: [u8; 3] = [253, 174, 107];
/// Colour of cells the interface cuts.
pub const CUT: [u8; 3] = [203, 24, 29];

/// The affiliation of each active cell for the deformation fields `(ux, uy)` of the nodal
/// vector `x`: `Some(true)` solid, `Some(false)` fluid, `None` cut, decided at the cell's
/// 5 × 5 sample points by `x - u(x) ∈ Ŝ` (seed Def. 6.6).
pub fn cell_affiliation(
    dofs: &DofHandler,
    x: &[f64],
    solid: &dyn ReferenceSolid,
    ux: usize,
) -> Vec<Option<bool>> {
    cell_affiliation_guarded(dofs, x, solid, ux, None)
}

/// [`cell_affiliation`] with the kernel's guard: a sample point `x` of initial point
/// `x − u(x) ∈ Ŝ` counts as solid only if `J = det(I − ∇u)` there lies in
/// `[det_min, 1/det_min]` (if `det_min` is given; the kernel's [`FsiParams::solid_det_min`]).
///
/// Why: the kernel treats points failing the guard as fluid, and a picture without it shows
/// them as solid (csm-1, g = 8, level 5: a strip of points with `J` between −0.70 and 0.34 beyond the
/// bar's end drawn as a solid "arm", `docs/results/csm1.md`).
///
/// [`FsiParams::solid_det_min`]: crate::physics::fully_eulerian::FsiParams::solid_det_min
pub fn cell_affiliation_guarded(
    dofs: &DofHandler,
    x: &[f64],
    solid: &dyn ReferenceSolid,
    ux: usize,
    det_min: Option<f64>,
) -> Vec<Option<bool>> {
    let nf = dofs.n_fields();
    let fe = dofs.fe();
    const N: usize = 5;
    (0..4 * dofs.n_patches())
        .map(|i| {
            let p = i / 4;
            let (kx, ky) = ((i % 4) & 1, (i % 4) >> 1);
            let nodes = dofs.patch_points(p);
            let gn = dofs.patch_nodes(p);
            let mut u = [0.0; 18];
            for k in 0..N_NODES {
                u[k] = x[gn[k] * nf + ux];
                u[9 + k] = x[gn[k] * nf + ux + 1];
            }
            let (mut any_s, mut any_f) = (false, false);
            for b in 0..N {
                for a in 0..N {
                    let r = [
                        (kx as f64 + a as f64 / (N - 1) as f64) / 2.0,
                        (ky as f64 + b as f64 / (N - 1) as f64) / 2.0,
                    ];
                    let (_, y, j) = point_ips_state(fe, &nodes, &u, r);
                    if solid.contains(y) && det_min.is_none_or(|d| passes_det_guard(j, d)) {
                        any_s = true;
                    } else {
                        any_f = true;
                    }
                }
            }
            match (any_s, any_f) {
                (true, false) => Some(true),
                (false, true) => Some(false),
                _ => None,
            }
        })
        .collect()
}

/// [`cell_affiliation`] as numbers for VTU cell data: 1 solid, 0 fluid, 0.5 cut.
pub fn affiliation_values(
    dofs: &DofHandler,
    x: &[f64],
    solid: &dyn ReferenceSolid,
    ux: usize,
) -> Vec<f64> {
    cell_affiliation(dofs, x, solid, ux)
        .into_iter()
        .map(|a| match a {
            Some(true) => 1.0,
            Some(false) => 0.0,
            None => 0.5,
        })
        .collect()
}

/// The current position of reference points `X`: `x` with `x - u(x) = X`, by the fixed point
/// `x ← X + u(x)` (a contraction where `|∇u| < 1`); points that leave the mesh, and points
/// where 30 iterations do not converge, are dropped.
///
/// Why the convergence check: the iteration is not a contraction where the extension is
/// steep, and the unconverged last iterate was drawn as if it were a boundary point (csm-1,
/// g = 8, level 4: the bar's upper tip corner `(0.6, 0.21)` was drawn at `(0.554, 0.034)`,
/// residual `|x − u(x) − X| = 1.4e-3`, instead of at `(0.547, 0.022)`; `docs/results/csm1.md`).
pub fn deformed_points(
    mesh: &QuadMesh,
    dofs: &DofHandler,
    x: &[f64],
    ux: usize,
    reference: &[[f64; 2]],
) -> Vec<[f64; 2]> {
    let loc = PointLocator::new(mesh, dofs);
    let mut vals = vec![0.0; dofs.n_fields()];
    reference
        .iter()
        .filter_map(|&xr| {
            let mut y = xr;
            for _ in 0..30 {
                let at = loc.locate(y)?;
                loc.evaluate_into(x, &at, &mut vals);
                let next = [xr[0] + vals[ux], xr[1] + vals[ux + 1]];
                let step = (next[0] - y[0]).hypot(next[1] - y[1]);
                y = next;
                if step < 1e-12 {
                    return Some(y);
                }
            }
            // The residual of the last iterate: accept what is converged to drawing accuracy.
            let at = loc.locate(y)?;
            loc.evaluate_into(x, &at, &mut vals);
            let r = (y[0] - vals[ux] - xr[0]).hypot(y[1] - vals[ux + 1] - xr[1]);
            (r <= 1e-9).then_some(y)
        })
        .collect()
}

/// `line` with every segment split into pieces of length at most `step`.
pub fn densify(line: &[[f64; 2]], step: f64) -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(line.len());
    for seg in line.windows(2) {
        let len = (seg[1][0] - seg[0][0]).hypot(seg[1][1] - seg[0][1]);
        let n = ((len / step).ceil() as usize).clamp(1, 100_000);
        for k in 0..n {
            let t = k as f64 / n as f64;
            out.push([
                seg[0][0] + t * (seg[1][0] - seg[0][0]),
                seg[0][1] + t * (seg[1][1] - seg[0][1]),
            ]);
        }
    }
    if let Some(&last) = line.last() {
        out.push(last);
    }
    out
}

/// What [`write_affiliation_picture`] draws.
pub struct AffiliationPicture<'a> {
    /// The reference solid.
    pub solid: &'a dyn ReferenceSolid,
    /// Field index of `u_x` (`u_y` follows).
    pub ux: usize,
    /// The reference interface as polylines (e.g. `turek_hron_bar_boundary`), drawn deformed.
    pub reference_boundary: &'a [Vec<[f64; 2]>],
    /// Zoom box.
    pub window: Option<([f64; 2], [f64; 2])>,
    /// Title.
    pub title: String,
    /// Colour the cells by this value per cell instead of the affiliation (cut cells keep
    /// their colour only in the affiliation mode).
    pub cell_values: Option<&'a [f64]>,
    /// Draw the cell edges.
    pub draw_edges: bool,
}

/// Writes a PNG of the mesh with solid / fluid / cut cells coloured (or `cell_values`) and the
/// current interface (the deformed reference boundary) in red.
///
/// # Errors
/// Output errors.
pub fn write_affiliation_picture(
    path: &Path,
    mesh: &QuadMesh,
    dofs: &DofHandler,
    x: &[f64],
    pic: &AffiliationPicture,
    width_px: u32,
) -> Result<()> {
    // Straight reference edges bend: sample them at half the smallest cell size.
    let step = 0.5 * mesh.h_min();
    let overlay = pic
        .reference_boundary
        .iter()
        .map(|line| deformed_points(mesh, dofs, x, pic.ux, &densify(line, step)))
        .collect();
    let affiliation = cell_affiliation(dofs, x, pic.solid, pic.ux);
    write_affiliation_picture_with(path, dofs, pic, width_px, &affiliation, overlay)
}

/// [`write_affiliation_picture`] with the cells' affiliation (as [`cell_affiliation`]) and
/// the red polylines given (`pic.reference_boundary` is not used).
///
/// # Errors
/// Output errors.
pub fn write_affiliation_picture_with(
    path: &Path,
    dofs: &DofHandler,
    pic: &AffiliationPicture,
    width_px: u32,
    affiliation: &[Option<bool>],
    overlay: Vec<Vec<[f64; 2]>>,
) -> Result<()> {
    let cells = cell_quads(dofs);
    let colors: Vec<[u8; 3]> = affiliation
        .iter()
        .map(|a| match a {
            Some(true) => SOLID,
            Some(false) => FLUID,
            None => CUT,
        })
        .collect();
    let mp = MeshPicture {
        points: dofs.node_points(),
        cells: &cells,
        cell_colors: if pic.cell_values.is_some() {
            None
        } else {
            Some(&colors)
        },
        cell_values: pic.cell_values,
        draw_edges: pic.draw_edges,
        window: pic.window,
        title: pic.title.clone(),
        overlay_polylines: overlay,
    };
    write_mesh_picture(path, &mp, width_px)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fe::FeQ;
    use crate::ips::reference_solid::Disk;
    use crate::mesh::coarse;
    use std::sync::Arc;

    #[test]
    fn affiliation_of_a_shifted_disk_and_its_deformed_boundary() {
        let cm = Arc::new(coarse::rectangle([-1.0, -1.0], [1.0, 1.0], 1, 1).unwrap());
        let mesh = QuadMesh::new(cm, 4).unwrap();
        let dofs = DofHandler::new(&mesh, FeQ::Q1, 2);
        // u = (0.25, 0): the solid is the disk moved right by 0.25.
        let mut x = vec![0.0; dofs.n_dofs()];
        for n in 0..dofs.n_nodes() {
            x[2 * n] = 0.25;
        }
        let disk = Disk {
            center: [0.0, 0.0],
            radius: 0.4,
        };
        let aff = cell_affiliation(&dofs, &x, &disk, 0);
        let pts = dofs.node_points();
        let cells = cell_quads(&dofs);
        for (c, a) in cells.iter().zip(&aff) {
            let m = [
                c.iter().map(|&k| pts[k][0]).sum::<f64>() / 4.0,
                c.iter().map(|&k| pts[k][1]).sum::<f64>() / 4.0,
            ];
            let d = (m[0] - 0.25).hypot(m[1]) - 0.4;
            // Cells of diameter 0.177: far from the circle the affiliation is decided.
            if d < -0.1 {
                assert_eq!(*a, Some(true));
            } else if d > 0.1 {
                assert_eq!(*a, Some(false));
            }
        }
        assert!(aff.iter().any(|a| a.is_none()));
        let moved = deformed_points(&mesh, &dofs, &x, 0, &[[0.4, 0.0], [0.0, -0.4]]);
        assert!((moved[0][0] - 0.65).abs() < 1e-12 && moved[0][1].abs() < 1e-12);
        assert!((moved[1][0] - 0.25).abs() < 1e-12 && (moved[1][1] + 0.4).abs() < 1e-12);
    }

    #[test]
    fn deformed_points_drops_an_unconverged_fixed_point() {
        let cm = Arc::new(coarse::rectangle([-1.0, -1.0], [1.0, 1.0], 1, 1).unwrap());
        let mesh = QuadMesh::new(cm, 3).unwrap();
        let dofs = DofHandler::new(&mesh, FeQ::Q1, 2);
        // u(x) = −x: x − u(x) = 2x = X has the solution x = X / 2, but the fixed point
        // x ← X − x alternates between X and 0 inside the mesh and is not drawn (it used to
        // be drawn at its 30th iterate, X); u(x) = −0.5 x (factor −0.5) converges to X / 1.5.
        let field = |c: f64| {
            let mut x = vec![0.0; dofs.n_dofs()];
            for n in 0..dofs.n_nodes() {
                let p = dofs.node_point(n);
                x[2 * n] = c * p[0];
                x[2 * n + 1] = c * p[1];
            }
            x
        };
        let reference = [[1e-3, 0.0]];
        assert!(deformed_points(&mesh, &dofs, &field(-1.0), 0, &reference).is_empty());
        let moved = deformed_points(&mesh, &dofs, &field(-0.5), 0, &reference);
        assert!((moved[0][0] - 1e-3 / 1.5).abs() < 1e-12, "{moved:?}");
    }
}
