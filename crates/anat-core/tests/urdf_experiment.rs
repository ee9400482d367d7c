//! The `<anat:experiment>` element: read into the model's setup (tip, locks,
//! rest posture, gains), overridden by the caller's options, bad values
//! reported with the element, and the defaults the front ends take from it.

use anat_core::plan::default_rest;
use anat_core::robots::ANAT_URDF;
use anat_core::urdf_experiment::NAMESPACE;
use anat_core::{Gains, Model, UrdfError, UrdfModel, UrdfOptions};

/// The embedded ANAT (7 joints, two leaves: no tip chosen) with `element`
/// inserted after `<robot ...>`.
fn anat_with(element: &str) -> String {
    let at = ANAT_URDF.find("<robot").unwrap();
    let end = at + ANAT_URDF[at..].find('>').unwrap();
    format!(
        "{} xmlns:anat=\"{NAMESPACE}\">\n{element}{}",
        &ANAT_URDF[..end],
        &ANAT_URDF[end + 1..]
    )
}

const EXPERIMENT: &str = r#"<anat:experiment tip="tool" rest="0.01 0.3 0.4 0.5 0.6">
  <anat:lock joint="joint6" position="0.2"/>
  <anat:lock joint="joint7" position="-0.1"/>
  <anat:gains kp="1 2 3 4 5" kd="0.5 0.5 0.5 0.5 0.5"/>
</anat:experiment>
"#;

fn load(text: &str, opts: &UrdfOptions) -> Result<UrdfModel, UrdfError> {
    UrdfModel::from_str_labeled(text, "test.urdf", opts)
}

#[test]
fn the_element_gives_tip_locks_rest_and_gains() {
    let m: Model<5> = load(&anat_with(EXPERIMENT), &UrdfOptions::default())
        .unwrap()
        .build()
        .unwrap();
    assert_eq!(m.tip().unwrap().name.as_str(), "tool");
    assert_eq!(m.locked_position("joint6"), Some(0.2));
    assert_eq!(m.locked_position("joint7"), Some(-0.1));
    // The same model as locking by hand, so the locks were applied.
    let by_hand: Model<5> = Model::from_urdf_str(
        ANAT_URDF,
        &UrdfOptions::default()
            .with_tip("tool")
            .lock("joint6", 0.2)
            .lock("joint7", -0.1),
    )
    .unwrap();
    assert_eq!(m.inertias(), by_hand.inertias());
    assert_eq!(m.tip(), by_hand.tip());
    assert_eq!(
        default_rest(&m).as_slice(),
        &[0.01, 0.3, 0.4, 0.5, 0.6],
        "rest posture"
    );
    let g = Gains::default_for(&m).unwrap();
    assert_eq!(g.kp.as_slice(), &[1.0, 2.0, 3.0, 4.0, 5.0]);
    assert_eq!(g.kd.as_slice(), &[0.5; 5]);
}

#[test]
fn the_callers_options_win() {
    let opts = UrdfOptions::default().lock("joint6", -0.3);
    let m: Model<5> = load(&anat_with(EXPERIMENT), &opts)
        .unwrap()
        .build()
        .unwrap();
    assert_eq!(m.locked_position("joint6"), Some(-0.3));
    assert_eq!(m.locked_position("joint7"), Some(-0.1));
    // A caller's lock of one more joint: a 4-joint model; the file's 5-vector
    // rest posture then fits no longer, which is an error naming it.
    let e = load(
        &anat_with(EXPERIMENT),
        &UrdfOptions::default().lock("joint5", 0.0),
    )
    .unwrap_err();
    assert!(
        matches!(
            &e,
            UrdfError::InvalidValue {
                attribute: "rest",
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn without_the_element_nothing_changes() {
    // The embedded ANAT, loaded as the experiment does: the paper's rest and
    // gains come from the model's name, its locks are recorded.
    let m = Model::<5>::anat();
    assert_eq!(m.setup().rest, None);
    assert_eq!(m.setup().gains, None);
    assert_eq!(m.locked_position("joint6"), Some(0.0));
    assert_eq!(default_rest(&m).as_slice(), &[0.0, 0.4, 0.5, 0.5, 0.4]);
    assert_eq!(Gains::default_for(&m), Some(Gains::paper()));
}

#[test]
fn lumped_joints_are_recorded_not_locked() {
    // The identified URDF's case: joint6/7 were folded in before writing. On
    // the 7-joint file they are still there, so this model keeps 7 joints.
    let el = r#"<anat:experiment><anat:lock joint="joint6" position="0.25" lumped="true"/></anat:experiment>
"#;
    let u = load(&anat_with(el), &UrdfOptions::default().with_tip("tool")).unwrap();
    assert_eq!(u.dof(), 7);
    let m: Model<7> = u.build().unwrap();
    assert_eq!(m.locked_position("joint6"), Some(0.25));
    // A caller asking for the lumped joint at its position: nothing to do.
    let opts = UrdfOptions::default().with_tip("tool").lock("joint6", 0.25);
    assert_eq!(load(&anat_with(el), &opts).unwrap().dof(), 7);
    // At another position: an error, not a silently different robot.
    let opts = UrdfOptions::default().with_tip("tool").lock("joint6", 0.0);
    let e = load(&anat_with(el), &opts).unwrap_err();
    assert!(
        matches!(
            &e,
            UrdfError::InvalidValue {
                attribute: "position",
                ..
            }
        ) && e.to_string().contains("joint6"),
        "{e}"
    );
}

#[test]
fn bad_elements_are_errors_naming_them() {
    let cases: [(&str, &str); 6] = [
        (
            r#"<anat:experiment tip="tool" rest="0 0.4 x 0.5 0.4"><anat:lock joint="joint6" position="0"/><anat:lock joint="joint7" position="0"/></anat:experiment>"#,
            "rest",
        ),
        (
            r#"<anat:experiment tip="tool"><anat:lock joint="joint6" position="0"/><anat:lock joint="joint7" position="nan"/></anat:experiment>"#,
            "position",
        ),
        (
            r#"<anat:experiment tip="tool"><anat:lock position="0"/></anat:experiment>"#,
            "joint",
        ),
        (
            r#"<anat:experiment tip="tool"><anat:lock joint="joint6" position="0"/><anat:lock joint="joint7" position="0"/><anat:gains kp="1 2 3 4 5" kd="1 2 3"/></anat:experiment>"#,
            "kd",
        ),
        (
            r#"<anat:experiment tip="tool"><anat:lock joint="joint6" position="0" lumped="yes"/></anat:experiment>"#,
            "lumped",
        ),
        (
            r#"<anat:experiment tip="tool"><anat:rest q="0"/></anat:experiment>"#,
            "child",
        ),
    ];
    for (el, attr) in cases {
        let e = load(&anat_with(el), &UrdfOptions::default()).unwrap_err();
        assert!(
            matches!(&e, UrdfError::InvalidValue { attribute, .. } if *attribute == attr),
            "{el}: {e}"
        );
        assert!(e.to_string().contains("test.urdf"), "{e}");
    }
    // Non-positive gains and a rest posture outside the limits: the model's
    // own checks, with the value.
    let el = r#"<anat:experiment tip="tool"><anat:lock joint="joint6" position="0"/><anat:lock joint="joint7" position="0"/><anat:gains kp="1 2 3 4 -5" kd="1 1 1 1 1"/></anat:experiment>"#;
    let u = load(&anat_with(el), &UrdfOptions::default()).unwrap();
    assert!(u.build::<5>().unwrap_err().to_string().contains("-5"));
    let el = r#"<anat:experiment tip="tool" rest="0.5 0 0 0 0"><anat:lock joint="joint6" position="0"/><anat:lock joint="joint7" position="0"/></anat:experiment>"#;
    let u = load(&anat_with(el), &UrdfOptions::default()).unwrap();
    let e = u.build::<5>().unwrap_err();
    assert!(
        matches!(e, anat_core::Error::PositionOutOfLimits { joint: 1, .. }),
        "{e}"
    );
}

#[test]
fn elements_of_other_namespaces_are_ignored() {
    let text = ANAT_URDF.replacen(
        "<robot name=\"anat\"",
        "<robot name=\"anat\" xmlns:other=\"urn:other\"",
        1,
    );
    let at = text.find("<link").unwrap();
    let text = format!(
        "{}<other:experiment rest=\"not numbers\"/>\n{}",
        &text[..at],
        &text[at..]
    );
    let m: Model<5> = load(&text, &anat_core::robots::anat_options(0.0, 0.0))
        .unwrap()
        .build()
        .unwrap();
    assert_eq!(m.setup().rest, None);
}
