//! The `usf` binary: everything lives in the library; this maps its result to an exit code.

use std::io::Write;
use std::process::ExitCode;

fn main() -> ExitCode {
    match usf::cli::run(std::env::args_os()) {
        Ok(code) => code,
        Err(err) => {
            // A closed pipe (`usf theory | head`) is the reader's choice, not a failure.
            if err
                .chain()
                .filter_map(|e| e.downcast_ref::<std::io::Error>())
                .any(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
            {
                return ExitCode::SUCCESS;
            }
            let mut msg = format!("usf: error: {err}");
            for cause in err.chain().skip(1) {
                msg.push_str(&format!(": {cause}"));
            }
            let _ = writeln!(std::io::stderr(), "{msg}");
            ExitCode::FAILURE
        }
    }
}
