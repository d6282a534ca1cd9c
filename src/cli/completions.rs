//! `usf completions SHELL`: the shell's completion script, generated from the same clap
//! definitions that parse the arguments, so it cannot drift from them.

use clap::Args;
use clap_complete::Shell;
use std::io::Write;

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  usf completions bash > ~/.local/share/bash-completion/completions/usf\n  usf completions zsh > ~/.zfunc/_usf\n  usf completions fish > ~/.config/fish/completions/usf.fish"
)]
pub struct CompletionsArgs {
    /// The shell to complete for.
    pub shell: Shell,
}

/// Writes the completion script to `out`.
pub fn run(args: &CompletionsArgs, out: &mut impl Write) -> anyhow::Result<()> {
    let mut cmd = super::visible_command();
    clap_complete::generate(args.shell, &mut cmd, "usf", out);
    Ok(())
}
