/*!
`polfuse`: polarization from PDAVIS events and frames, the command line.

The library is [`polfuse_pipeline`] (the streaming fuser, the reconstructor, evaluation, the settings
record, the embedded sample), re-exported here under its old paths ([`fuse`], [`reconstruct`],
[`eval`], [`settings`], [`sample`]); the data model and file formats live in [`polfuse_io`]
(re-exported as [`io`]). This package adds the command line: [`cli::Cli`] (argument definitions) and
one module per subcommand under [`cli`], which parse arguments, show progress and print.
*/

// The argument definitions' doc comments are clap's --help text, written for a terminal: `<N>ms` and
// `[[90,45],[135,0]]` there are literal, not HTML or links.
#[allow(rustdoc::invalid_html_tags, rustdoc::broken_intra_doc_links)]
pub mod cli;

pub use polfuse_io as io;
pub use polfuse_pipeline::{eval, fuse, reconstruct, sample, settings};
