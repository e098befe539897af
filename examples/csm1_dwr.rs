//! The csm-1 DWR loop against interface-only refinement by the same solver path
//! (`problems::csm_dwr::run` with `CsmRefinement::Dwr` or `Interface`), g = 2, Q1: one JSON
//! line per cycle on stdout.
//!
//! `cargo run --release --example csm1_dwr -- [dwr|interface] LEVEL CYCLES MAX_DOFS`
use eulerfsi::problems::csm::CsmParams;
use eulerfsi::problems::csm_dwr::{self, CsmDwrSettings, CsmRefinement};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let refinement = match args.get(1).map(String::as_str) {
        Some("interface") => CsmRefinement::Interface,
        _ => CsmRefinement::Dwr,
    };
    let level: u8 = args.get(2).map_or(3, |s| s.parse().expect("LEVEL"));
    let cycles: usize = args.get(3).map_or(4, |s| s.parse().expect("CYCLES"));
    let max_dofs: usize = args.get(4).map_or(50_000, |s| s.parse().expect("MAX_DOFS"));
    let mut p = CsmParams {
        gravity: 2.0,
        target_level: level,
        ..Default::default()
    };
    // As `eulerfsi csm1`'s defaults.
    p.pseudo_time.remesh_every = 2;
    p.newton.verbose = std::env::var("VERBOSE").is_ok();
    let s = CsmDwrSettings {
        cycles,
        max_dofs,
        refinement,
        ..Default::default()
    };
    let r = csm_dwr::run(
        &p,
        &s,
        &mut |c| println!("{}", serde_json::to_string(c).expect("serializable")),
        &mut |_| {},
    );
    if let Err(e) = r {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}
