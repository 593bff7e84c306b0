//! Issue 18, bug 6: a controller that creates the state service first with iceoryx2's defaults
//! (`open_or_create`, as iceoryx2's examples do) makes the server fail with a message naming the
//! setting that differs, and saying that controllers must `open`.

use aeroplant::ipc::services::create_node;
use aeroplant::ipc::{IpcOptions, ServerPorts, ServiceNames, StateMsg};
use iceoryx2::prelude::*;

#[test]
fn bug6_services_created_with_defaults_are_named_setting_by_setting() {
    let opts = IpcOptions {
        instance: "i18v-b6".to_string(),
        prefix: Some(format!("i18v_b6_{}_", std::process::id())),
    };
    let node = create_node(&opts, "test-controller").expect("node");
    let names = ServiceNames::new(&opts.instance);
    let _theirs = node
        .service_builder(&ServiceName::new(&names.state).unwrap())
        .publish_subscribe::<StateMsg>()
        .open_or_create()
        .expect("the state service with iceoryx2's defaults");
    let err = match ServerPorts::open(&opts) {
        Ok(_) => panic!("the server must refuse services with other settings"),
        Err(e) => e.to_string(),
    };
    assert!(err.contains("max_subscribers"), "{err}");
    assert!(err.contains("needs 16 (differs)"), "{err}");
    assert!(err.contains("must `open`"), "{err}");
    assert!(err.contains("test-controller"), "{err}");
}
