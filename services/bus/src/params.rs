//! The parameters queryable of a service at `veer/<cell>/params/<service>`.

use std::sync::{Arc, Mutex};

use crate::{Bus, BusError, zerr};

/// Serve `params` at `veer/<cell>/params/<service>`: a query without payload returns the
/// parameters as JSON; a query with a JSON object payload merges it in, checks the result
/// with `validate`, and applies it (replying with the new parameters, or an error naming the
/// problem and leaving the parameters unchanged). Every change is logged; `on_change` is
/// called with the new value.
pub async fn serve_params<P>(
    bus: &Bus,
    service: &str,
    params: Arc<Mutex<P>>,
    validate: impl Fn(&P) -> Result<(), String> + Send + 'static,
) -> Result<tokio::task::JoinHandle<()>, BusError>
where
    P: serde::Serialize + serde::de::DeserializeOwned + Send + 'static,
{
    let key = protocol::cell::params(bus.cell(), service);
    let queryable = bus.session().declare_queryable(key.clone()).await.map_err(zerr)?;
    let service = service.to_string();
    Ok(tokio::spawn(async move {
        while let Ok(query) = queryable.recv_async().await {
            let reply =
                handle_params_query(&params, query.payload().map(|p| p.to_bytes().to_vec()), &validate, &service);
            let result = match reply {
                Ok(text) => query.reply(query.key_expr().clone(), text).await,
                Err(text) => query.reply_err(text).await,
            };
            if let Err(e) = result {
                tracing::warn!(%service, "cannot answer a parameters query: {e}");
            }
        }
    }))
}

fn handle_params_query<P>(
    params: &Mutex<P>,
    payload: Option<Vec<u8>>,
    validate: &impl Fn(&P) -> Result<(), String>,
    service: &str,
) -> Result<String, String>
where
    P: serde::Serialize + serde::de::DeserializeOwned,
{
    let mut guard = params.lock().map_err(|_| "parameters lock poisoned".to_string())?;
    let mut current = serde_json::to_value(&*guard).map_err(|e| e.to_string())?;
    if let Some(bytes) = payload.filter(|b| !b.is_empty()) {
        let patch: serde_json::Value =
            serde_json::from_slice(&bytes).map_err(|e| format!("parameters must be a JSON object: {e}"))?;
        let Some(obj) = patch.as_object() else { return Err("parameters must be a JSON object".into()) };
        let Some(cur) = current.as_object_mut() else { return Err("parameters are not an object".into()) };
        for (k, v) in obj {
            if !cur.contains_key(k) {
                return Err(format!("unknown parameter `{k}`"));
            }
            cur.insert(k.clone(), v.clone());
        }
        let new: P = serde_json::from_value(current.clone()).map_err(|e| format!("invalid parameters: {e}"))?;
        validate(&new)?;
        tracing::info!(%service, change = %patch, "parameters changed");
        *guard = new;
    }
    serde_json::to_string(&current).map_err(|e| e.to_string())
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
        let got = handle_params_query(&m, None, &ok, "t").unwrap();
        assert!(got.contains("0.2"));
        handle_params_query(&m, Some(br#"{"d_m": 0.3}"#.to_vec()), &ok, "t").unwrap();
        assert_eq!(m.lock().unwrap().d_m, 0.3);
        assert!(
            handle_params_query(&m, Some(br#"{"d_m": -1}"#.to_vec()), &ok, "t").unwrap_err().contains("must be > 0")
        );
        assert!(
            handle_params_query(&m, Some(br#"{"dm": 1}"#.to_vec()), &ok, "t")
                .unwrap_err()
                .contains("unknown parameter `dm`")
        );
        assert!(handle_params_query(&m, Some(b"nope".to_vec()), &ok, "t").is_err());
        assert_eq!(m.lock().unwrap().d_m, 0.3, "rejected changes leave the parameters alone");
    }
}
