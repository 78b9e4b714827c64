//! One module per subcommand: a little glue over library calls.

pub mod info;
