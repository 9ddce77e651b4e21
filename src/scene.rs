//! `tandem scene --kind indoor|outdoor --seed N --out FILE.xml`: a procedural scene
//! (sim::procedural), written whole.
use std::path::PathBuf;

use sim::procedural::{SceneKind, generate};

use crate::CliError;

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum Kind {
    /// A room: furniture, shelves, doors, windows, lamps.
    Indoor,
    /// A field, yard, park, street or forest edge: buildings, vehicles, fences, trees.
    Outdoor,
}

#[derive(clap::Args)]
pub struct SceneArgs {
    /// Which world.
    #[arg(long, value_enum)]
    kind: Kind,
    /// The scene's seed: the same seed and kind give the same file.
    #[arg(long)]
    seed: u64,
    /// The MJCF file to write.
    #[arg(long)]
    out: PathBuf,
}

pub fn scene(a: SceneArgs) -> Result<(), CliError> {
    let kind = match a.kind {
        Kind::Indoor => SceneKind::Indoor,
        Kind::Outdoor => SceneKind::Outdoor,
    };
    let file = crate::output::OutFile::prepare(&a.out, "--out")?;
    let models = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes/models");
    let scene = generate(kind, a.seed, &models);
    file.write(&scene.mjcf)?;
    crate::console::say!("wrote {}: {}", a.out.display(), scene.summary)?;
    Ok(())
}
