//! `manifold`: Manifold's tool for everything but training.

mod bench;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "manifold", version, about = "Learn and use motion manifolds on any Vulkan, Metal or DX12 GPU")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Time the kernels and the autoencoder's training step on this machine's GPU.
    Bench(bench::Args),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Bench(args) => bench::run(&args),
    }
}
