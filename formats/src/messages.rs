//! Text from files made safe for messages, and panics turned into errors.

use std::io::Write;

/// `text` as it may reach a terminal: control characters (escape sequences included) written as
/// `\u{1b}` and the like, and at most `max_chars` characters kept, the rest shown as `...`.
/// Names and uris from a file go through this before they are put in a message.
pub fn printable(text: &str, max_chars: usize) -> String {
    let mut out = String::with_capacity(text.len().min(max_chars + 8));
    for (count, c) in text.chars().enumerate() {
        if count == max_chars {
            out.push_str("...");
            break;
        }
        if c.is_control() {
            out.extend(c.escape_unicode());
        } else {
            out.push(c);
        }
    }
    out
}

/// A name from a file (mesh, object, material, uri) for a message: [`printable`], 80 characters.
pub(crate) fn name_for_message(name: &str) -> String {
    printable(name, 80)
}

thread_local! {
    static INSIDE_GUARD: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs third-party parsing code that may panic on malformed input, turning a panic into
/// `Err(message)`. While it runs, the hook from [`install_panic_hook`] stays silent.
pub(crate) fn guarded<T>(f: impl FnOnce() -> T) -> std::result::Result<T, String> {
    let was_inside = INSIDE_GUARD.with(|g| g.replace(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    INSIDE_GUARD.with(|g| g.set(was_inside));
    result.map_err(|payload| {
        payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "parser panicked".to_string())
            .lines()
            .next()
            .unwrap_or_default()
            .to_string()
    })
}

/// Installs a panic hook that keeps quiet about the parser panics tbn turns into errors and
/// prints other panics as one line. For binaries; libraries leave the hook to the application.
pub fn install_panic_hook() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if INSIDE_GUARD.with(|g| g.get()) {
            return;
        }
        if std::env::var_os("RUST_BACKTRACE").is_some() {
            previous(info);
        } else {
            let message = info
                .payload()
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| info.payload().downcast_ref::<String>().cloned())
                .unwrap_or_default();
            // A stderr that cannot be written (a full disk) is no reason to abort.
            let _ = writeln!(
                std::io::stderr(),
                "tbn: internal error: {} (please report this)",
                printable(&message, 1000)
            );
        }
    }));
}
