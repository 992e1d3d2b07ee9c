//! URDF from outside (issue 25, point 3): inputs the mutation tests (`tests/fuzz.rs`) found
//! or aimed at, each a clear error instead of a crash.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

/// A chain of `n` links joined by fixed joints.
fn fixed_chain(n: usize) -> String {
    let mut s = String::from("<robot name=\"chain\">\n");
    for i in 0..n {
        s.push_str(&format!("<link name=\"l{i}\"/>\n"));
    }
    for i in 1..n {
        s.push_str(&format!(
            "<joint name=\"j{i}\" type=\"fixed\"><parent link=\"l{}\"/><child link=\"l{i}\"/></joint>\n",
            i - 1
        ));
    }
    s.push_str("</robot>\n");
    s
}

/// The walks over the tree recurse once per link: a chain of 10⁵ fixed joints overflowed the
/// stack of the thread reading it (a crash no error can report); now it is refused by size.
#[test]
fn a_chain_too_long_for_any_arm_is_refused_not_walked() {
    let Err(e) = sim::urdf::from_urdf_str(&fixed_chain(100_000)) else { panic!("a chain of 10⁵ links accepted") };
    let e = e.to_string();
    assert!(e.contains("100000 links") && e.contains("at most 1024"), "{e}");
    // Within the limit the same chain is read and found to have no moving joint.
    let Err(e) = sim::urdf::from_urdf_str(&fixed_chain(1000)) else { panic!("a chain without joints accepted") };
    let e = e.to_string();
    assert!(e.contains("no revolute or continuous joints"), "{e}");
}
