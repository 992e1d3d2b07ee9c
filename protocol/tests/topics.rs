//! The topic table of ARCHITECTURE.md names the keys of `protocol::TOPICS`, each once: a
//! topic added to the table in code and not in the docs (or the other way) fails here.

use protocol::TOPICS;

#[test]
fn the_architecture_table_has_every_topic_and_no_other() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../ARCHITECTURE.md");
    let text = std::fs::read_to_string(path).expect("ARCHITECTURE.md beside the protocol crate");
    let start = text.find("| key (after `veer/<cell>/`) |").expect("the topic table of ARCHITECTURE.md");
    let mut documented = Vec::new();
    for row in text[start..].lines().skip(2).take_while(|l| l.starts_with('|')) {
        let first = row.split('|').nth(1).unwrap_or_default();
        for key in first.split(',').map(|k| k.trim().trim_matches('`')) {
            // Liveliness and parameters are per service, the local path's tokens per socket:
            // not topics of the table.
            if key.contains("<service>") || key.contains("<socket>") || key.starts_with('…') {
                continue;
            }
            documented.push(key.replace("arm/<arm>/", "arm/*/"));
            // How it goes between services of one host, said in the row as in the code.
            let pattern = key.replace("arm/<arm>/", "arm/*/");
            if let Some(t) = TOPICS.iter().find(|t| t.pattern() == pattern) {
                assert_eq!(
                    row.contains("by the local path"),
                    t.local,
                    "{key}: the local path in the table and the code"
                );
                assert_eq!(
                    row.contains("through shared memory"),
                    t.shm,
                    "{key}: shared memory in the table and the code"
                );
            }
        }
    }
    let mut table: Vec<String> = TOPICS.iter().map(|t| t.pattern()).collect();
    table.sort();
    let mut sorted = documented.clone();
    sorted.sort();
    assert_eq!(sorted, table, "ARCHITECTURE.md's topic table and protocol::TOPICS");
    sorted.dedup();
    assert_eq!(sorted.len(), documented.len(), "a key documented twice: {documented:?}");
}
