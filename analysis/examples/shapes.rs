//! Writes the §7.2.4 formation picture (N = 2…8, the 1.7 m lattice arrowhead with its designed
//! edges and hop groups) to `DIR/formations.{png,svg}`: `cargo run --release -p analysis
//! --example shapes -- docs`.

fn main() {
    let out = std::env::args().nth(1).unwrap_or_else(|| "docs".into());
    match analysis::plots::shapes::write(
        std::path::Path::new(&out),
        &[2, 3, 4, 5, 6, 7, 8, 10],
        1.7,
    ) {
        Ok(files) => {
            for f in files {
                println!("wrote {}", f.display());
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
