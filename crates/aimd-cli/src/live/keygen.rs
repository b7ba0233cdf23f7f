//! `aimd-cli keygen`: the key files of a live run (docs/live.md, "Keys").

use super::parse_range;
use crate::Failure;
use aimd_live::keyfiles::{self, ControlKeys};
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub(crate) struct KeygenArgs {
    /// The control unit's key directory: created with new keys (control.key and master.key
    /// with mode 0600, control.pub), or, with --agents and existing keys, read.
    #[arg(long)]
    out: PathBuf,
    /// Also write the key directory of a host of these agents (A..B), derived from the
    /// master key: control.pub and agents.keys (mode 0600).
    #[arg(long, value_parser = parse_range)]
    agents: Option<std::ops::Range<usize>>,
    /// Where the agents' directory goes [default: OUT/agents].
    #[arg(long)]
    agents_out: Option<PathBuf>,
    /// Replace existing control-unit keys (every agent key derived from them stops working).
    #[arg(long)]
    force: bool,
}

pub(crate) fn run(a: &KeygenArgs) -> Result<(), Failure> {
    let exists = a.out.join(keyfiles::MASTER_KEY).exists();
    let keys = if exists && a.agents.is_some() && !a.force {
        ControlKeys::read(&a.out).map_err(|e| Failure::Input(e.to_string()))?
    } else {
        let keys = ControlKeys::generate().map_err(|e| Failure::Run(e.to_string()))?;
        keyfiles::write_control(&a.out, &keys, a.force).map_err(|e| Failure::Input(e.to_string()))?;
        eprintln!(
            "wrote the control unit's keys to {} (control.key and master.key are secret: keep them there)",
            a.out.display()
        );
        keys
    };
    if let Some(r) = &a.agents {
        let max = aimd_live::frame::MAX_AGENTS;
        if r.end > max {
            return Err(Failure::Input(format!(
                "--agents {}..{}: agent ids are below {max}",
                r.start, r.end
            )));
        }
        let dir = a.agents_out.clone().unwrap_or_else(|| a.out.join("agents"));
        keyfiles::write_agents(&dir, &keys, r.start as u32..r.end as u32).map_err(|e| Failure::Input(e.to_string()))?;
        eprintln!(
            "wrote the keys of agents {}..{} to {} (give that directory to the host of those agents)",
            r.start,
            r.end,
            dir.display()
        );
    }
    Ok(())
}
