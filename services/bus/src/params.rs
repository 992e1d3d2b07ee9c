//! The parameters of a service: read at `veer/<cell>/params/<service>`, changed at
//! `veer/<cell>/params/<service>/set/<identity>`.
//!
//! Reading and changing are two keys so that access control can tell them apart: the
//! secured cell (`config/secure/router.json5`) lets every member of the cell read, and only
//! the `operator` identity query `…/set/operator` (the router checks the identity: its
//! certificate and login), so the identity in a change's key is the one the router let
//! through. In an open cell nothing checks it: it is what the client says it is. Every
//! change is logged with it.

use std::sync::{Arc, Mutex};

use crate::{Bus, BusError, zerr};

/// A parameters query: a read, or a change by an identity.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Op {
    Read,
    Set { identity: String },
}

/// Serve `params` at `veer/<cell>/params/<service>`: a query without payload returns the
/// parameters as JSON (a payload there is refused, changing nothing); a query at
/// `veer/<cell>/params/<service>/set/<identity>` with a JSON object payload merges it in,
/// checks the result with `validate`, and applies it (replying with the new parameters, or
/// an error naming the problem and leaving the parameters unchanged). Every change is
/// logged with the identity.
pub async fn serve_params<P>(
    bus: &Bus,
    service: protocol::Service,
    params: Arc<Mutex<P>>,
    validate: impl Fn(&P) -> Result<(), String> + Send + 'static,
) -> Result<tokio::task::JoinHandle<()>, BusError>
where
    P: serde::Serialize + serde::de::DeserializeOwned + Send + 'static,
{
    let key = protocol::cell::params(bus.cell(), service);
    let set_prefix = protocol::cell::params_set(bus.cell(), service, "");
    let read = bus.session().declare_queryable(key.clone()).await.map_err(zerr)?;
    let set = bus.session().declare_queryable(format!("{set_prefix}*")).await.map_err(zerr)?;
    let service = service.name();
    Ok(tokio::spawn(async move {
        loop {
            let (query, op) = tokio::select! {
                q = read.recv_async() => match q { Ok(q) => (q, Ok(Op::Read)), Err(_) => break },
                q = set.recv_async() => match q {
                    Ok(q) => { let op = set_op(q.key_expr().as_str(), &set_prefix); (q, op) }
                    Err(_) => break,
                },
            };
            let payload = query.payload().map(|p| p.to_bytes().to_vec());
            let reply = op.and_then(|op| handle_params_query(&params, op, payload, &validate, service));
            let result = match reply {
                Ok(text) => query.reply(query.key_expr().clone(), text).await,
                Err(text) => {
                    tracing::warn!(%service, key = %query.key_expr(), "parameters query refused: {text}");
                    query.reply_err(text).await
                }
            };
            if let Err(e) = result {
                tracing::warn!(%service, "cannot answer a parameters query: {e}");
            }
        }
    }))
}

/// The identity of a change queried at `key`: `<prefix><identity>`, one plain chunk (a
/// query with a wildcard there names nobody).
fn set_op(key: &str, prefix: &str) -> Result<Op, String> {
    let identity = key.strip_prefix(prefix).unwrap_or("");
    if identity.is_empty() || identity.contains(['/', '*', '$', '?', '#']) {
        return Err(format!("a change is a query on {prefix}<identity>, one identity; `{key}` names none"));
    }
    Ok(Op::Set { identity: identity.to_string() })
}

fn handle_params_query<P>(
    params: &Mutex<P>,
    op: Op,
    payload: Option<Vec<u8>>,
    validate: &impl Fn(&P) -> Result<(), String>,
    service: &str,
) -> Result<String, String>
where
    P: serde::Serialize + serde::de::DeserializeOwned,
{
    let payload = payload.filter(|b| !b.is_empty());
    let mut guard = params.lock().map_err(|_| "parameters lock poisoned".to_string())?;
    let mut current = serde_json::to_value(&*guard).map_err(|e| e.to_string())?;
    match (op, payload) {
        (Op::Read, None) => {}
        (Op::Read, Some(_)) => {
            return Err(format!(
                "params/{service} only reads; a change is a query on params/{service}/set/<identity> (`veer param set`), which a secured cell allows to the operator only"
            ));
        }
        (Op::Set { .. }, None) => return Err("a change needs a JSON object of the parameters to change".into()),
        (Op::Set { identity }, Some(bytes)) => {
            let (new, value, patch) = apply_change(&*guard, &bytes, validate)?;
            tracing::info!(%service, by = %identity, change = %patch, "parameters changed by {identity}");
            *guard = new;
            current = value;
        }
    }
    serde_json::to_string(&current).map_err(|e| e.to_string())
}

/// `current` with the change `patch` (the bytes of a JSON object naming some of its
/// parameters) merged in and checked with `validate`: the new parameters, them as JSON, and
/// the patch; or why not (an unknown name, a value of the wrong type, a refusal of
/// `validate`). The bytes come from outside: anything may be in them.
pub fn apply_change<P>(
    current: &P,
    patch: &[u8],
    validate: &impl Fn(&P) -> Result<(), String>,
) -> Result<(P, serde_json::Value, serde_json::Value), String>
where
    P: serde::Serialize + serde::de::DeserializeOwned,
{
    let mut value = serde_json::to_value(current).map_err(|e| e.to_string())?;
    let patch: serde_json::Value =
        serde_json::from_slice(patch).map_err(|e| format!("parameters must be a JSON object: {e}"))?;
    let Some(obj) = patch.as_object() else { return Err("parameters must be a JSON object".into()) };
    let Some(cur) = value.as_object_mut() else { return Err("parameters are not an object".into()) };
    for (k, v) in obj {
        if !cur.contains_key(k) {
            return Err(format!("unknown parameter `{k}`"));
        }
        cur.insert(k.clone(), v.clone());
    }
    let new: P = serde_json::from_value(value.clone()).map_err(|e| format!("invalid parameters: {e}"))?;
    validate(&new)?;
    Ok((new, value, patch))
}

/// The value behind `m` now (a poisoned lock still holds the last value written).
pub fn latest<T: Clone>(m: &Mutex<T>) -> T {
    m.lock().map(|p| p.clone()).unwrap_or_else(|p| p.into_inner().clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Serialize, serde::Deserialize, Debug, PartialEq)]
    struct P {
        d_m: f64,
        method: String,
    }

    #[test]
    fn params_queries_merge_validate_and_reject() {
        let m = Mutex::new(P { d_m: 0.2, method: "ex".into() });
        let ok = |p: &P| if p.d_m > 0.0 { Ok(()) } else { Err(format!("d_m = {} must be > 0", p.d_m)) };
        let op = || Op::Set { identity: "operator".into() };
        let got = handle_params_query(&m, Op::Read, None, &ok, "t").unwrap();
        assert!(got.contains("0.2"));
        handle_params_query(&m, op(), Some(br#"{"d_m": 0.3}"#.to_vec()), &ok, "t").unwrap();
        assert_eq!(m.lock().unwrap().d_m, 0.3);
        assert!(
            handle_params_query(&m, op(), Some(br#"{"d_m": -1}"#.to_vec()), &ok, "t")
                .unwrap_err()
                .contains("must be > 0")
        );
        assert!(
            handle_params_query(&m, op(), Some(br#"{"dm": 1}"#.to_vec()), &ok, "t")
                .unwrap_err()
                .contains("unknown parameter `dm`")
        );
        assert!(handle_params_query(&m, op(), Some(b"nope".to_vec()), &ok, "t").is_err());
        assert!(handle_params_query(&m, op(), None, &ok, "t").unwrap_err().contains("needs a JSON object"));
        // A change on the read key is refused: reading and changing are apart.
        let e = handle_params_query(&m, Op::Read, Some(br#"{"d_m": 0.5}"#.to_vec()), &ok, "t").unwrap_err();
        assert!(e.contains("only reads") && e.contains("params/t/set/<identity>"), "{e}");
        assert_eq!(m.lock().unwrap().d_m, 0.3, "rejected changes leave the parameters alone");
    }

    #[test]
    fn a_change_names_one_identity_in_its_key() {
        let prefix = "veer/c/params/control/set/";
        assert_eq!(set_op("veer/c/params/control/set/operator", prefix), Ok(Op::Set { identity: "operator".into() }));
        for key in [
            "veer/c/params/control/set/*",
            "veer/c/params/control/set/**",
            "veer/c/params/control/set/a/b",
            "veer/c/params/**",
        ] {
            assert!(set_op(key, prefix).is_err(), "{key}");
        }
    }
}
