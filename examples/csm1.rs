//! Quick driver (replaced below).
use eulerfsi::problems::csm::{self, CsmParams};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let g: f64 = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(2.0);
    let l: u8 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(4);
    let mut p = CsmParams { gravity: g, target_level: l, ..Default::default() };
    p.newton.verbose = true;
    match csm::solve(&p) {
        Ok((r, _)) => println!("{}", serde_json::to_string_pretty(&r).unwrap()),
        Err(e) => println!("error: {e}"),
    }
}
