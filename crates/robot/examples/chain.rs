//! Prints the chain a URDF reduces to: `cargo run -p npd-robot --example
//! chain -- FILE.urdf [tip_link] [joint=value ...]`.
fn main() {
    let mut args = std::env::args().skip(1);
    let path = args.next().expect("a URDF path");
    let mut spec = npd_robot::ChainSpec::default();
    for a in args {
        match a.split_once('=') {
            Some((j, v)) => spec
                .fixed_joints
                .push((j.to_owned(), v.parse().expect("a number"))),
            None => spec.tip_link = Some(a),
        }
    }
    match npd_robot::urdf::read_file(std::path::Path::new(&path), &spec) {
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
        Ok(c) => {
            println!("{} from {}: {} joints", c.name, c.base_link, c.dof());
            for j in &c.joints {
                println!(
                    "  {} ({:?}, axis {:?}) moves {} of {:.4} kg; limits {:?}",
                    j.name,
                    j.kind,
                    j.axis().as_slice(),
                    j.link,
                    j.body.mass,
                    j.limits
                );
            }
        }
    }
}
