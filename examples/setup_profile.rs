use eulerfsi::fe::{DofHandler, FeQ};
use eulerfsi::mesh::{coarse, QuadMesh};
use std::sync::Arc;
use std::time::Instant;
fn main() {
    let cm = Arc::new(coarse::rectangle([0.0, 0.0], [4.0, 4.0], 4, 4).unwrap());
    let mesh = QuadMesh::new(cm, 8).unwrap();
    for _ in 0..3 {
        let t = Instant::now();
        let d = DofHandler::new(&mesh, FeQ::Q1, 1);
        let t1 = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let p = d.sparsity_pattern();
        let t2 = t.elapsed().as_secs_f64();
        println!("dofs {t1:.3} pattern {t2:.3} nnz {}", p.n_nonzeros());
    }
}
