//! The scenario parser: any text is either an error or a scenario that
//! survives a round trip through TOML and through `scenario show`.
#![no_main]
use libfuzzer_sys::fuzz_target;
use rhplan::config::Scenario;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(s) = Scenario::from_toml(text) {
        let again = Scenario::from_toml(&s.to_toml()).expect("a parsed scenario re-parses");
        assert_eq!(again, s);
        let shown = Scenario::from_toml(&s.annotated_toml()).expect("`scenario show` re-parses");
        assert_eq!(shown, s);
        // Overrides on it are errors or valid scenarios, never panics.
        let _ = s.with_set(text.lines().next().unwrap_or(""));
    }
});
