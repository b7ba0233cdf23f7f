//! One module per subcommand of `aimd-cli`.

pub(crate) mod run;
