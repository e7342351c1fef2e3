//! Helpers shared by this workspace's command-line programs.

/// clap's error message without its usage block, on one line, for `error: ...`.
pub fn clap_error_line(e: &clap::Error) -> String {
    let text = e.render().to_string();
    // The first paragraph is the message (a list of missing arguments continues it on
    // indented lines); the usage block follows a blank line.
    let msg: Vec<&str> = text
        .trim_start()
        .lines()
        .take_while(|l| !l.trim().is_empty())
        .map(str::trim)
        .collect();
    let msg = msg.join(" ");
    let msg = msg.strip_prefix("error:").unwrap_or(&msg).trim();
    if msg.is_empty() {
        "invalid arguments (see --help)".to_string()
    } else {
        format!("{msg} (see --help)")
    }
}
