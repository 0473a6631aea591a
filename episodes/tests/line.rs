//! The firmware's output lines: every line prints and parses back to the same values, the
//! module's documented example is what the code writes, and malformed lines are refused.

use proptest::prelude::*;
use tfstl::controller::Strategy as Ctl;
use tfstl_episodes::line::{
    Board, Count, CounterKind, Decode, EpisodeEnd, EpisodeOutcome, EpisodeStart, Error, Firmware,
    Fpu, Line, Outcome, Panic, Ran, Run, Stack, Step, Summary, Transpose, milli, parse_line,
};

/// A message as the firmware writes them: one line, no blanks at either end.
fn message() -> impl Strategy<Value = String> {
    "[!-~]([ -~]{0,40}[!-~])?"
}

/// A word (no blanks).
fn word() -> impl Strategy<Value = String> {
    "[a-z0-9][a-z0-9-]{0,12}"
}

fn kind(cycles: bool) -> CounterKind {
    if cycles {
        CounterKind::Cycles
    } else {
        CounterKind::Instructions
    }
}

fn count() -> impl Strategy<Value = Count> {
    (any::<bool>(), any::<u64>()).prop_map(|(c, n)| Count { kind: kind(c), n })
}

fn outcome() -> impl Strategy<Value = Outcome<String>> {
    prop_oneof![Just(Outcome::Ok), message().prop_map(Outcome::Failed)]
}

fn strategy() -> impl Strategy<Value = Ctl> {
    prop_oneof![
        Just(Ctl::OpenLoop),
        Just(Ctl::Tf),
        any::<u8>().prop_map(Ctl::TfStar)
    ]
}

fn line() -> impl Strategy<Value = Line> {
    prop_oneof![
        (
            word(),
            any::<u32>(),
            any::<u32>(),
            any::<u32>(),
            any::<u32>()
        )
            .prop_map(
                |(variant, nh, ne, blob_bytes, episodes)| Line::Firmware(Firmware {
                    variant,
                    nh,
                    ne,
                    blob_bytes,
                    episodes
                })
            ),
        (
            word(),
            any::<u32>(),
            any::<u32>(),
            word(),
            any::<Option<u8>>(),
            any::<bool>()
        )
            .prop_map(|(name, cpuid, sysclk_hz, clock, flash_ws, c)| {
                Line::Board(Board {
                    name,
                    cpuid,
                    sysclk_hz,
                    clock,
                    flash_ws,
                    counter: kind(c),
                })
            }),
        (any::<u32>(), any::<u32>(), any::<bool>()).prop_map(|(cpacr, fpscr, ok)| Line::Fpu(Fpu {
            cpacr,
            fpscr,
            ok
        })),
        (count(), outcome()).prop_map(|(count, outcome)| Line::Decode(Decode { count, outcome })),
        outcome().prop_map(|outcome| Line::Transpose(Transpose { outcome })),
        (
            any::<u32>(),
            strategy(),
            any::<u16>(),
            any::<u16>(),
            any::<i64>()
        )
            .prop_map(|(index, strategy, samples, steps, x_cov_milli)| {
                Line::Episode(EpisodeStart {
                    index,
                    strategy,
                    samples,
                    steps,
                    x_cov_milli,
                })
            }),
        (any::<u16>(), count(), any::<u8>()).prop_map(|(t, count, adapt)| Line::Step(Step {
            t,
            count,
            adapt
        })),
        (
            any::<u32>(),
            any::<u64>(),
            any::<u32>(),
            any::<u8>(),
            any::<u64>(),
            any::<bool>()
        )
            .prop_map(
                |(index, hash, rho_bits, max_adapt, expected_hash, matched)| {
                    Line::Result(EpisodeEnd {
                        index,
                        outcome: EpisodeOutcome::Ran(Ran {
                            hash,
                            rho_bits,
                            max_adapt,
                            expected_hash,
                            matched,
                        }),
                    })
                }
            ),
        (any::<u32>(), message()).prop_map(|(index, m)| Line::Result(EpisodeEnd {
            index,
            outcome: EpisodeOutcome::Failed(m)
        })),
        (any::<u32>(), any::<u32>(), any::<u32>(), any::<u32>()).prop_map(
            |(peak, boot, control_loop, size)| Line::Stack(Stack {
                peak,
                boot,
                control_loop,
                size
            })
        ),
        (any::<u32>(), any::<u32>(), any::<bool>()).prop_map(|(episodes, failed, ok)| {
            Line::Summary(Summary {
                episodes,
                failed,
                ok,
            })
        }),
        message().prop_map(|m| Line::Error(Error(m))),
        message().prop_map(|m| Line::Panic(Panic(m))),
    ]
}

/// Lines whose last field is free text (a shorter message is still a message).
fn ends_in_text(l: &Line) -> bool {
    matches!(
        l,
        Line::Error(_)
            | Line::Panic(_)
            | Line::Decode(Decode {
                outcome: Outcome::Failed(_),
                ..
            })
            | Line::Transpose(Transpose {
                outcome: Outcome::Failed(_)
            })
            | Line::Result(EpisodeEnd {
                outcome: EpisodeOutcome::Failed(_),
                ..
            })
    )
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 2000,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Every value every line carries survives print → parse (also with a serial line's
    /// `\r\n`).
    #[test]
    fn round_trip(l in line()) {
        let text = l.to_string();
        prop_assert!(!text.contains('\n'));
        prop_assert_eq!(parse_line(&text), Ok(Some(l.clone())));
        prop_assert_eq!(parse_line(&format!("{text}\r\n")), Ok(Some(l)));
    }

    /// A line that lost its last word, or one of whose keys was renamed, is refused: never
    /// read as another line.
    #[test]
    fn damaged_lines_are_refused(l in line(), pick in any::<prop::sample::Index>()) {
        let text = l.to_string();
        let words: Vec<&str> = text.split(' ').collect();
        if !ends_in_text(&l) {
            let short = words[..words.len() - 1].join(" ");
            prop_assert!(parse_line(&short).is_err(), "{}", short);
        }
        let keyed: Vec<usize> = (1..words.len()).filter(|&i| words[i].contains('=')).collect();
        if !keyed.is_empty() && !ends_in_text(&l) {
            let i = keyed[pick.index(keyed.len())];
            let (k, v) = words[i].split_once('=').unwrap();
            let renamed = format!("{k}x={v}");
            let mut bad = words.clone();
            bad[i] = &renamed;
            let bad = bad.join(" ");
            prop_assert!(parse_line(&bad).is_err(), "{}", bad);
        }
    }
}

/// The example in `line`'s module documentation: each line parses, prints back unchanged, and
/// the whole reads as a run.
#[test]
fn documented_example_is_what_the_code_writes() {
    let src = include_str!("../src/line.rs");
    let block: Vec<&str> = src
        .lines()
        .skip_while(|l| l.trim() != "//! ```text")
        .skip(1)
        .take_while(|l| l.trim() != "//! ```")
        .map(|l| l.strip_prefix("//! ").unwrap_or(l))
        .collect();
    assert!(block.len() >= 12, "example block not found");
    for l in &block {
        let parsed = parse_line(l)
            .unwrap_or_else(|e| panic!("{l}: {e}"))
            .unwrap_or_else(|| panic!("{l}: no tag"));
        assert_eq!(&parsed.to_string(), l);
    }
    let run = Run::parse(&block.join("\n")).unwrap();
    assert_eq!(run.firmware.unwrap().variant, "h32");
    assert_eq!(run.board.unwrap().counter, CounterKind::Cycles);
    assert_eq!(run.episodes.len(), 2);
    assert_eq!(run.episodes[0].steps.len(), 2);
    assert_eq!(run.episodes[1].start.strategy, Ctl::TfStar(3));
    assert!(matches!(
        run.episodes[1].end,
        Some(EpisodeOutcome::Failed(ref m)) if m == "step 0: non-finite control"
    ));
    assert!(!run.summary.unwrap().ok);
}

#[test]
fn runs_keep_their_order() {
    let ok = "fw variant=h32 nh=32 ne=16 blob_bytes=1 episodes=1\n\
              qemu: some other output\n\
              episode 0 strategy=tfstar3 m=4 steps=2 x_cov_milli=8000\n\
              step t=0 instr=1000 adapt=3\n\
              step t=1 instr=800 adapt=2\n\
              result 0 hash=0x00000000000000ff rho=0xc0900000 rho_milli=-4500 max_adapt=3 \
              expected_hash=0x00000000000000ff ok\n\
              summary episodes=1 failed=0 ok\n";
    let r = Run::parse(ok).unwrap();
    let e = &r.episodes[0];
    assert_eq!(
        e.steps[1],
        Step {
            t: 1,
            count: Count {
                kind: CounterKind::Instructions,
                n: 800
            },
            adapt: 2
        }
    );
    assert_eq!(r.summary.map(|s| s.ok), Some(true));
    assert!(r.board.is_none());
    // A step with no episode running, a result for another episode, episodes out of order, a
    // step after its episode's result.
    for bad in [
        "step t=0 instr=1 adapt=0",
        "episode 0 strategy=tf m=1 steps=1 x_cov_milli=0\nresult 1 FAILED x",
        "episode 1 strategy=tf m=1 steps=1 x_cov_milli=0",
        "episode 0 strategy=tf m=1 steps=1 x_cov_milli=0\nresult 0 FAILED x\nstep t=1 instr=1 adapt=0",
    ] {
        assert!(Run::parse(bad).is_err(), "{bad}");
    }
}

#[test]
fn refuses_what_the_writer_never_writes() {
    for bad in [
        "step t=0 instr=1 adapt=0 extra",
        "step t=0 instr=-1 adapt=0",
        "step t=0 ticks=1 adapt=0",
        "step t=70000 instr=1 adapt=0",
        "step  t=0 instr=1 adapt=0",
        "fpu cpacr=0xf00000 fpscr=0x00000000 ok",
        "fpu cpacr=0x00f00000 fpscr=0x00000000 maybe",
        "episode 0 strategy=tfstar03 m=1 steps=1 x_cov_milli=0",
        "episode 0 strategy=fast m=1 steps=1 x_cov_milli=0",
        "result 0 hash=0x00000000000000ff rho=0x3f800000 rho_milli=999 max_adapt=0 \
         expected_hash=0x00000000000000ff ok",
        "decode instr=5",
        "decode instr=5 FAILED",
        "error",
        "summary episodes=1 failed=0",
    ] {
        assert!(parse_line(bad).is_err(), "{bad}");
    }
    assert_eq!(
        parse_line("suite nn (thumbv7em-none-eabihf under QEMU)"),
        Ok(None)
    );
    assert_eq!(parse_line(""), Ok(None));
    assert_eq!(milli(f32::NAN), i64::MIN);
    assert_eq!(milli(-4.5), -4500);
}
