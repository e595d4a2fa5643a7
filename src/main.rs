//! The `spinerig` command line: argument parsing (in `cli/`, one module per subcommand) over the library.

mod cli;

use std::process::ExitCode;

use clap::Parser;

/// SIGINT and SIGTERM: a thread of their own waits for them, removes every unfinished temporary
/// output (`spinerig::io::remove_temporaries`, after a commit in progress) and exits with 128 + the
/// signal, as a shell reports it. SIGKILL cannot be caught: a hidden `.NAME.*.tmp` may then remain.
#[cfg(unix)]
fn catch_signals() {
    // SAFETY: plain libc calls on a local, zero-initialised signal set; the mask is set before any other
    // thread exists, so every thread inherits it and only the waiting thread receives these signals.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGINT);
        libc::sigaddset(&mut set, libc::SIGTERM);
        if libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut()) != 0 {
            return;
        }
        std::thread::spawn(move || {
            let mut sig: libc::c_int = 0;
            // SAFETY: `set` is a valid signal set owned by this thread; `sig` is written by sigwait.
            if libc::sigwait(&set, &mut sig) == 0 {
                let n = spinerig::io::remove_temporaries();
                if n > 0 {
                    eprintln!("interrupted: removed {n} unfinished output file(s)");
                }
                std::process::exit(128 + sig);
            }
        });
    }
}

fn main() -> ExitCode {
    #[cfg(unix)]
    catch_signals();
    // SPINERIG_LIMITS=frames=N,trace_points=N,file_bytes=N,model_bytes=N,jobs=N,joints=N lowers or raises the limits.
    if let Some(v) = std::env::var_os("SPINERIG_LIMITS") {
        match spinerig::limits::Limits::parse(&v.to_string_lossy()) {
            Ok(l) => spinerig::limits::set(l),
            Err(e) => {
                eprintln!("error: SPINERIG_LIMITS: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    let args = match cli::Cli::try_parse() {
        Ok(a) => a,
        // A value out of range is one sentence (`invalid value '-1' for '--fps <N>': …`), like every
        // other error; the rest (usage, help, version) is clap's own output.
        Err(e) if e.kind() == clap::error::ErrorKind::ValueValidation => {
            let text = e.to_string();
            eprintln!("{}", text.lines().next().unwrap_or_default());
            return ExitCode::from(2);
        }
        Err(e) => e.exit(),
    };
    match cli::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
