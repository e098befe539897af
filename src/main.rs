//! The `eulerfsi` program: a thin shell over the library; parsing, configuration files,
//! progress and the summary are in [`cli`].

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
