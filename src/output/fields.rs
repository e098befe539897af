//! Writing finite element solutions on quadtree meshes as VTU files.

use super::vtu::{write_vtu, DataArray, VtuMesh};
use crate::error::Result;
use crate::fe::element::CHILD_NODES;
use crate::fe::DofHandler;
use crate::mesh::{QuadMesh, INTERIOR};
use std::path::Path;

/// Active cells as quads of dof-handler nodes (lexicographic vertex order).
pub fn cell_quads(dofs: &DofHandler) -> Vec<[usize; 4]> {
    let mut cells = Vec::with_capacity(4 * dofs.n_patches());
    for p in 0..dofs.n_patches() {
        let nodes = dofs.patch_nodes(p);
        for cn in CHILD_NODES {
            cells.push(cn.map(|k| nodes[k]));
        }
    }
    cells
}

/// Writes the fields of `x` at the nodes, vector fields given as pairs of field indices
/// (`vectors`), and per cell the refinement level, the patch index and the smallest boundary id
/// of its faces (255 for interior cells), plus any `extra_cell_data`.
pub fn write_solution(
    path: &Path,
    mesh: &QuadMesh,
    dofs: &DofHandler,
    x: &[f64],
    scalars: &[(&str, usize)],
    vectors: &[(&str, [usize; 2])],
    extra_cell_data: &[(&str, &[f64])],
) -> Result<()> {
    let nf = dofs.n_fields();
    let cells = cell_quads(dofs);
    let level: Vec<f64> = mesh.cells().iter().map(|c| c.level as f64).collect();
    let patch: Vec<f64> = (0..cells.len()).map(|i| (i / 4) as f64).collect();
    let bid: Vec<f64> = mesh
        .cells()
        .iter()
        .map(|c| {
            (0..4)
                .map(|f| mesh.face_boundary_id(c, f))
                .min()
                .unwrap_or(INTERIOR) as f64
        })
        .collect();
    let scalar_data: Vec<(String, Vec<f64>)> = scalars
        .iter()
        .map(|(n, f)| {
            (
                n.to_string(),
                (0..dofs.n_nodes()).map(|k| x[k * nf + f]).collect(),
            )
        })
        .collect();
    let vector_data: Vec<(String, Vec<[f64; 2]>)> = vectors
        .iter()
        .map(|(n, [a, b])| {
            (
                n.to_string(),
                (0..dofs.n_nodes())
                    .map(|k| [x[k * nf + a], x[k * nf + b]])
                    .collect(),
            )
        })
        .collect();
    let mut point_data: Vec<(&str, DataArray)> = Vec::new();
    for (n, v) in &scalar_data {
        point_data.push((n.as_str(), DataArray::Scalar(v)));
    }
    for (n, v) in &vector_data {
        point_data.push((n.as_str(), DataArray::Vector2(v)));
    }
    let mut cell_data: Vec<(&str, DataArray)> = vec![
        ("level", DataArray::Scalar(&level)),
        ("patch", DataArray::Scalar(&patch)),
        ("boundary_id", DataArray::Scalar(&bid)),
    ];
    for (n, v) in extra_cell_data {
        cell_data.push((n, DataArray::Scalar(v)));
    }
    write_vtu(
        path,
        &VtuMesh {
            points: dofs.node_points(),
            cells: &cells,
        },
        &point_data,
        &cell_data,
    )
}
