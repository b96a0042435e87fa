/*!
`polfuse`: polarization from PDAVIS events and frames.

This root package holds the pipeline pieces that join the workspace crates, and the command line
([`cli`]). The data model and file formats live in [`polfuse_io`] (re-exported as [`io`]).

Main items: [`sample`] (the embedded default recording), [`fuse`] (frames, complementary filter,
E2P and the arbiter over a recording), [`reconstruct`] (E2P and Polarization FireNet
on recordings), [`cli::Cli`] (argument definitions) and one
module per subcommand under [`cli`].
*/

pub mod cli;
pub mod eval;
pub mod fuse;
pub mod reconstruct;
pub mod sample;
pub mod settings;

pub use polfuse_io as io;
