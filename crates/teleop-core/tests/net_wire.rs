//! The UDP link's wire format, authentication and transport (`teleop_core::net`): bit-exact
//! round trips, every rejection reason and its count, a seeded fuzz of the decoder (random
//! bytes, bit flips of valid datagrams), the MAC, the anti-replay window and the session
//! rule, key files, and two real `Link`s on 127.0.0.1 (an exchange, a wrong key, a
//! restart, a garbage flood). Every socket is on 127.0.0.1, nothing is sent elsewhere
//! (one link is made with a TEST-NET peer to check it is refused without a key, and sends
//! nothing), and every loop is bounded in count (at most 1000 packets an exchange, 1000
//! datagrams a flood) and time.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use teleop_core::control::packet::{
    Echo, FeedbackPacket, ForwardPacket, Receipt, IMPULSE_MAX, PACKET_MAX,
};
use teleop_core::net::auth::{
    self, load_key, open, seal, Admitted, Key, SessionGate, KEY_MAX, KEY_MIN, REPLAY_WINDOW,
};
use teleop_core::net::link::{Link, LinkSettings, MasterLink, Receiver, SlaveLink};
use teleop_core::net::wire::{
    self, crc32, decode_feedback, decode_forward, encode_feedback, encode_forward, AuthMode, Ids,
    Reject, Wire, FEEDBACK_LEN, FORWARD_LEN, MAGIC, MAX_LEN, TAG_LEN, VERSION,
};
use teleop_core::Error;

/// The header's ids of a sender of `session` that has heard no peer yet.
fn ids(session: u64) -> Ids {
    Ids { session, heard: 0 }
}

/// xorshift64*: a small deterministic generator for the fuzz loops.
struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }

    fn fill(&mut self, buf: &mut [u8]) {
        for b in buf {
            *b = self.next() as u8;
        }
    }
}

fn key(b: u8) -> Key {
    Key::new(&[b; 32]).unwrap()
}

fn fwd(seq: u64) -> ForwardPacket {
    ForwardPacket {
        seq,
        sent: seq as f64 * 1e-3,
        q: 0.1 * (seq as f64 * 1e-3).sin(),
        qd: 0.1 * (seq as f64 * 1e-3).cos(),
        aux: [0.5, -0.25, 1e-9, 3.0],
        link_up: true,
    }
}

fn fb(seq: u64) -> FeedbackPacket {
    FeedbackPacket {
        seq,
        sent: seq as f64 * 1e-3 + 7.0,
        q: 0.2,
        qd: -0.3,
        t_e: 0.04,
        torque: -0.1,
        impulse: seq as f64 * 1e-4,
        echo: Some(Echo {
            seq: seq.saturating_sub(55),
            sent: seq.saturating_sub(55) as f64 * 1e-3,
            q: 0.19,
        }),
        aux: [0.0, 1.0, -2.0, 0.125],
        link_up: seq.is_multiple_of(2),
    }
}

fn fwd_bits(p: &ForwardPacket) -> Vec<u64> {
    let mut v = vec![p.seq, p.sent.to_bits(), p.q.to_bits(), p.qd.to_bits()];
    v.extend(p.aux.iter().map(|a| a.to_bits()));
    v.push(u64::from(p.link_up));
    v
}

fn fb_bits(p: &FeedbackPacket) -> Vec<u64> {
    let mut v = vec![
        p.seq,
        p.sent.to_bits(),
        p.q.to_bits(),
        p.qd.to_bits(),
        p.t_e.to_bits(),
        p.torque.to_bits(),
        p.impulse.to_bits(),
    ];
    match p.echo {
        Some(e) => v.extend([1, e.seq, e.sent.to_bits(), e.q.to_bits()]),
        None => v.push(0),
    }
    v.extend(p.aux.iter().map(|a| a.to_bits()));
    v.push(u64::from(p.link_up));
    v
}

/// Extreme but plausible values: bounds, signed zeros, subnormals, the largest finite.
const EXTREMES: [f64; 9] = [
    PACKET_MAX,
    -PACKET_MAX,
    0.0,
    -0.0,
    f64::MIN_POSITIVE,
    -5e-324,
    1.0 + f64::EPSILON,
    -123.456,
    std::f64::consts::PI,
];

#[test]
fn forward_round_trip_is_bit_exact() {
    let mut n = 0;
    for (i, &x) in EXTREMES.iter().enumerate() {
        for seq in [0, 1, u64::MAX - 1, u64::MAX] {
            for sent in [f64::MAX, -f64::MAX, -0.0, 5e-324, x] {
                let p = ForwardPacket {
                    seq,
                    sent,
                    q: x,
                    qd: EXTREMES[(i + 1) % EXTREMES.len()],
                    aux: [
                        EXTREMES[(i + 2) % 9],
                        EXTREMES[(i + 3) % 9],
                        EXTREMES[(i + 4) % 9],
                        -x,
                    ],
                    link_up: seq.is_multiple_of(2),
                };
                for session in [0, 1, u64::MAX, 0x0123_4567_89AB_CDEF] {
                    let mut buf = [0u8; FORWARD_LEN];
                    encode_forward(&p, ids(session), AuthMode::None, &mut buf);
                    let d = decode_forward(&buf, true).unwrap();
                    assert_eq!(fwd_bits(&d.packet), fwd_bits(&p));
                    assert_eq!((d.session, d.auth), (session, AuthMode::None));
                    n += 1;
                }
            }
        }
    }
    assert_eq!(n, 9 * 4 * 5 * 4);
}

#[test]
fn feedback_round_trip_is_bit_exact() {
    for (i, &x) in EXTREMES.iter().enumerate() {
        for echo in [
            None,
            Some(Echo {
                seq: u64::MAX,
                sent: -f64::MAX,
                q: x,
            }),
            Some(Echo {
                seq: 0,
                sent: 0.0,
                q: 0.0,
            }),
        ] {
            for impulse in [IMPULSE_MAX, -IMPULSE_MAX, -0.0, x] {
                let p = FeedbackPacket {
                    seq: u64::MAX - i as u64,
                    sent: f64::MAX,
                    q: x,
                    qd: -x,
                    t_e: EXTREMES[(i + 1) % 9],
                    torque: EXTREMES[(i + 2) % 9],
                    impulse,
                    echo,
                    aux: [x, -x, EXTREMES[(i + 5) % 9], 0.0],
                    link_up: i % 2 == 1,
                };
                let mut buf = [0u8; FEEDBACK_LEN];
                encode_feedback(&p, ids(u64::MAX - 3), AuthMode::None, &mut buf);
                let d = decode_feedback(&buf, true).unwrap();
                assert_eq!(fb_bits(&d.packet), fb_bits(&p));
                assert_eq!(d.session, u64::MAX - 3);
                // Through seal/open, keyed.
                let k = key(9);
                let mut b = [0u8; MAX_LEN];
                let n = seal(&p, ids(42), Some(&k), &mut b);
                let d = open::<FeedbackPacket>(&b[..n], Some(&k), true).unwrap();
                assert_eq!(fb_bits(&d.packet), fb_bits(&p));
                assert_eq!((d.session, d.auth), (42, AuthMode::HmacSha256));
            }
        }
    }
}

#[test]
fn the_layout_is_the_documented_table() {
    let p = fwd(0x1122_3344_5566_7788);
    let mut b = [0u8; FORWARD_LEN];
    let header = Ids {
        session: 0xA1A2_A3A4_A5A6_A7A8,
        heard: 0xB1B2_B3B4_B5B6_B7B8,
    };
    encode_forward(&p, header, AuthMode::None, &mut b);
    assert_eq!(b[0..4], MAGIC);
    assert_eq!(&b[0..4], b"TASP");
    assert_eq!(
        (b[4], b[5], b[6], b[7]),
        (VERSION, 1, 1, AuthMode::None as u8)
    );
    assert_eq!(VERSION, 2);
    assert_eq!(b[8..16], 0xA1A2_A3A4_A5A6_A7A8u64.to_le_bytes());
    assert_eq!(b[16..24], 0xB1B2_B3B4_B5B6_B7B8u64.to_le_bytes());
    assert_eq!(b[24..32], p.seq.to_le_bytes());
    assert_eq!(b[32..40], p.sent.to_le_bytes());
    assert_eq!(b[40..48], p.q.to_le_bytes());
    assert_eq!(b[48..56], p.qd.to_le_bytes());
    for (i, a) in p.aux.iter().enumerate() {
        assert_eq!(b[56 + 8 * i..64 + 8 * i], a.to_le_bytes());
    }
    assert_eq!(b[88..92], crc32(&b[..88]).to_le_bytes());
    assert_eq!(b[92..108], [0u8; 16]);
    let d = decode_forward(&b, true).unwrap();
    assert_eq!((d.session, d.heard), (header.session, header.heard));

    let p = fb(1000);
    let mut b = [0u8; FEEDBACK_LEN];
    encode_feedback(&p, ids(5), AuthMode::HmacSha256, &mut b);
    assert_eq!((b[5], b[6], b[7]), (2, 0b11, 1));
    let e = p.echo.unwrap();
    let fields = [
        p.q.to_bits(),
        p.qd.to_bits(),
        p.t_e.to_bits(),
        p.torque.to_bits(),
        p.impulse.to_bits(),
        e.seq,
        e.sent.to_bits(),
        e.q.to_bits(),
    ];
    for (i, f) in fields.iter().enumerate() {
        assert_eq!(b[40 + 8 * i..48 + 8 * i], f.to_le_bytes(), "field {i}");
    }
    for (i, a) in p.aux.iter().enumerate() {
        assert_eq!(b[104 + 8 * i..112 + 8 * i], a.to_le_bytes());
    }
    assert_eq!(b[136..140], crc32(&b[..136]).to_le_bytes());
    // Sealed under a key, the tag is HMAC-SHA256 of bytes 0..140, truncated.
    let k = key(3);
    let mut s = [0u8; MAX_LEN];
    let n = seal(&p, ids(5), Some(&k), &mut s);
    assert_eq!((n, s[..140] == b[..140]), (FEEDBACK_LEN, true));
    assert_eq!(s[140..156], k.tag(&b[..140]));
    assert_eq!((FORWARD_LEN, FEEDBACK_LEN, TAG_LEN), (108, 156, 16));
    assert_eq!(
        (ForwardPacket::LEN, FeedbackPacket::LEN),
        (FORWARD_LEN, FEEDBACK_LEN)
    );
    assert_eq!(
        (ForwardPacket::KIND, FeedbackPacket::KIND),
        (wire::Kind::Forward, wire::Kind::Feedback)
    );
}

/// Recompute the CRC of a datagram of `len` bytes after an edit (a well-formed lie).
fn recrc(b: &mut [u8]) {
    let at = b.len() - TAG_LEN - 4;
    let c = crc32(&b[..at]);
    b[at..at + 4].copy_from_slice(&c.to_le_bytes());
}

fn fwd_datagram(p: &ForwardPacket) -> [u8; FORWARD_LEN] {
    let mut b = [0u8; FORWARD_LEN];
    encode_forward(p, ids(77), AuthMode::None, &mut b);
    b
}

fn fb_datagram(p: &FeedbackPacket) -> [u8; FEEDBACK_LEN] {
    let mut b = [0u8; FEEDBACK_LEN];
    encode_feedback(p, ids(77), AuthMode::None, &mut b);
    b
}

#[test]
fn every_wire_reason_is_refused_and_counted() {
    let mut rx: Receiver<ForwardPacket> = Receiver::new(None, 0.5, true).unwrap();
    let good = fwd_datagram(&fwd(10));
    let mut cases: Vec<(Vec<u8>, Reject)> = vec![
        (good[..FORWARD_LEN - 1].to_vec(), Reject::Size),
        (Vec::new(), Reject::Size),
        ([good.as_slice(), &[0]].concat(), Reject::Size),
        (fb_datagram(&fb(10)).to_vec(), Reject::Size),
    ];
    let edit = |f: &dyn Fn(&mut [u8]), crc: bool| {
        let mut b = good;
        f(&mut b);
        if crc {
            recrc(&mut b);
        }
        b.to_vec()
    };
    cases.push((edit(&|b| b[0] = b'X', true), Reject::Magic));
    cases.push((edit(&|b| b[4] = 1, true), Reject::Version)); // the format before `heard`
    cases.push((edit(&|b| b[4] = 0, false), Reject::Version));
    cases.push((edit(&|b| b[5] = 2, true), Reject::Kind));
    cases.push((edit(&|b| b[5] = 0xFF, true), Reject::Kind));
    cases.push((edit(&|b| b[40] ^= 0x10, false), Reject::Checksum));
    cases.push((edit(&|b| b[89] ^= 1, false), Reject::Checksum));
    cases.push((edit(&|b| b[6] |= 0x80, true), Reject::Malformed));
    cases.push((edit(&|b| b[7] = 7, true), Reject::Malformed));
    cases.push((edit(&|b| b[107] = 1, false), Reject::Malformed));
    let mut nan = fwd(11);
    nan.q = f64::NAN;
    cases.push((fwd_datagram(&nan).to_vec(), Reject::Invalid));
    let mut far = fwd(12);
    far.qd = 2.0 * PACKET_MAX;
    cases.push((fwd_datagram(&far).to_vec(), Reject::Invalid));
    let mut inf = fwd(13);
    inf.sent = f64::INFINITY;
    cases.push((fwd_datagram(&inf).to_vec(), Reject::Invalid));
    let mut aux = fwd(14);
    aux.aux[2] = f64::NEG_INFINITY;
    cases.push((fwd_datagram(&aux).to_vec(), Reject::Invalid));
    // A keyed datagram on a link without a key.
    let mut keyed = [0u8; MAX_LEN];
    let n = seal(&fwd(15), ids(77), Some(&key(1)), &mut keyed);
    cases.push((keyed[..n].to_vec(), Reject::Mac));

    // The first good packet is held, then every bad one is refused for its reason.
    assert_eq!(rx.receive(&good, 0.0), Ok(Receipt::Fresh));
    for (i, (bytes, why)) in cases.iter().enumerate() {
        assert_eq!(rx.receive(bytes, 0.001 * i as f64), Err(*why), "case {i}");
    }
    // Foreign: far ahead of the stream held.
    let far_ahead = fwd_datagram(&fwd(10 + (1 << 30)));
    assert_eq!(rx.receive(&far_ahead, 0.1), Err(Reject::Foreign));
    // Old (a duplicate) is accepted, not fresher.
    assert_eq!(rx.receive(&good, 0.1), Ok(Receipt::Old));

    let s = rx.stats();
    let expect = |r: Reject| cases.iter().filter(|(_, w)| *w == r).count() as u64;
    // The reasons of the cases: every one a datagram gives on its own (`Size` to `Mac`).
    let mac = Reject::ALL.iter().position(|r| *r == Reject::Mac).unwrap();
    for r in Reject::ALL[..=mac].iter().copied() {
        assert_eq!(s.rejected.get(r), expect(r), "{r}");
        assert!(s.rejected.get(r) > 0, "{r}");
    }
    assert_eq!(s.rejected.get(Reject::Foreign), 1);
    assert_eq!(s.packets_accepted, 2);
    assert_eq!(s.packets_rx, cases.len() as u64 + 3);
    assert_eq!(s.packets_rx, s.packets_accepted + s.rejected.total());
    assert_eq!(rx.held().map(|p| p.seq), Some(10));

    // Without the aux check, an aux value out of range passes.
    let mut lax: Receiver<ForwardPacket> = Receiver::new(None, 0.5, false).unwrap();
    assert_eq!(lax.receive(&fwd_datagram(&aux), 0.0), Ok(Receipt::Fresh));

    // Feedback: an absent echo whose bytes are not zero, a damaged echo.
    let mut frx: Receiver<FeedbackPacket> = Receiver::new(None, 0.5, true).unwrap();
    let mut no_echo = fb(20);
    no_echo.echo = None;
    let mut b = fb_datagram(&no_echo);
    assert_eq!(frx.receive(&b, 0.0), Ok(Receipt::Fresh));
    b[80] = 1;
    recrc(&mut b);
    assert_eq!(frx.receive(&b, 0.0), Err(Reject::Malformed));
    let mut bad_echo = fb(21);
    bad_echo.echo = Some(Echo {
        seq: 3,
        sent: f64::NAN,
        q: 0.0,
    });
    assert_eq!(
        frx.receive(&fb_datagram(&bad_echo), 0.0),
        Err(Reject::Invalid)
    );
    let mut imp = fb(22);
    imp.impulse = 2.0 * IMPULSE_MAX;
    assert_eq!(frx.receive(&fb_datagram(&imp), 0.0), Err(Reject::Invalid));
    assert_eq!(frx.receive(&fwd_datagram(&fwd(1)), 0.0), Err(Reject::Size));
    let s = frx.stats();
    assert_eq!(
        (
            s.rejected.get(Reject::Malformed),
            s.rejected.get(Reject::Invalid),
            s.rejected.get(Reject::Size)
        ),
        (1, 2, 1)
    );
}

#[test]
fn decoder_fuzz_random_bytes_never_accepted_never_panics() {
    let mut rng = XorShift(0x9E37_79B9_7F4A_7C15);
    let k = key(5);
    let mut plain_f: Receiver<ForwardPacket> = Receiver::new(None, 0.5, true).unwrap();
    let mut plain_b: Receiver<FeedbackPacket> = Receiver::new(None, 0.5, true).unwrap();
    let mut keyed_f: Receiver<ForwardPacket> = Receiver::new(Some(k.clone()), 0.5, true).unwrap();
    let mut keyed_b: Receiver<FeedbackPacket> = Receiver::new(Some(k), 0.5, true).unwrap();
    let mut buf = [0u8; 300];
    const N: u64 = 40_000;
    for i in 0..N {
        let len = match i % 4 {
            0 => rng.below(301) as usize,
            1 => FORWARD_LEN,
            2 => FEEDBACK_LEN,
            _ => [FORWARD_LEN, FEEDBACK_LEN][rng.below(2) as usize] + rng.below(3) as usize - 1,
        };
        let b = &mut buf[..len];
        rng.fill(b);
        // Half of the right-length ones get a valid prefix, to reach the deeper checks.
        if len >= 8 && rng.below(2) == 0 {
            b[..4].copy_from_slice(&MAGIC);
            b[4] = VERSION;
            b[5] = if len == FORWARD_LEN { 1 } else { 2 };
            b[6] &= 3;
            b[7] &= 1;
        }
        let b = &buf[..len];
        let t = i as f64 * 1e-3;
        assert!(plain_f.receive(b, t).is_err());
        assert!(plain_b.receive(b, t).is_err());
        assert!(keyed_f.receive(b, t).is_err());
        assert!(keyed_b.receive(b, t).is_err());
        assert!(decode_forward(b, false).is_err());
        assert!(decode_feedback(b, false).is_err());
    }
    for s in [plain_f.stats(), keyed_f.stats()] {
        assert_eq!((s.packets_rx, s.packets_accepted), (N, 0));
        assert_eq!(s.rejected.total(), N);
    }
    for s in [plain_b.stats(), keyed_b.stats()] {
        assert_eq!((s.packets_rx, s.packets_accepted), (N, 0));
    }
    // The prefixed datagrams reached the checksum on the plain link, the MAC on the keyed.
    assert!(plain_f.stats().rejected.get(Reject::Checksum) > 1000);
    assert!(keyed_f.stats().rejected.get(Reject::Mac) > 1000);
}

/// Flip bit `bit` of `b`.
fn flip(b: &mut [u8], bit: usize) {
    b[bit / 8] ^= 1 << (bit % 8);
}

#[test]
fn every_bit_flip_of_a_valid_datagram_is_refused() {
    let k = key(6);
    for keyed in [false, true] {
        let kk = keyed.then_some(&k);
        let mut f = [0u8; MAX_LEN];
        let nf = seal(&fwd(123), ids(9), kk, &mut f);
        let mut g = [0u8; MAX_LEN];
        let ng = seal(&fb(456), ids(9), kk, &mut g);
        assert!(open::<ForwardPacket>(&f[..nf], kk, true).is_ok());
        assert!(open::<FeedbackPacket>(&g[..ng], kk, true).is_ok());
        // Every single-bit flip.
        for bit in 0..nf * 8 {
            let mut b = f;
            flip(&mut b[..nf], bit);
            let r = open::<ForwardPacket>(&b[..nf], kk, true);
            assert!(r.is_err(), "forward keyed={keyed} bit {bit}");
            if keyed {
                assert_eq!(r, Err(Reject::Mac));
            }
        }
        for bit in 0..ng * 8 {
            let mut b = g;
            flip(&mut b[..ng], bit);
            let r = open::<FeedbackPacket>(&b[..ng], kk, true);
            assert!(r.is_err(), "feedback keyed={keyed} bit {bit}");
        }
        // Random flips of 2 to 4 bits (CRC-32 detects every error of up to 4 bits at
        // these lengths; with a key the MAC refuses any change).
        let mut rng = XorShift(0xD1B5_4A32_D192_ED03 ^ u64::from(keyed));
        for _ in 0..20_000 {
            let (src, n) = if rng.below(2) == 0 { (f, nf) } else { (g, ng) };
            let mut b = src;
            let flips = 2 + rng.below(3) as usize;
            let mut bits = [usize::MAX; 4];
            for i in 0..flips {
                let mut bit = rng.below(n as u64 * 8) as usize;
                while bits.contains(&bit) {
                    bit = rng.below(n as u64 * 8) as usize;
                }
                bits[i] = bit;
                flip(&mut b[..n], bit);
            }
            let r = if n == FORWARD_LEN {
                open::<ForwardPacket>(&b[..n], kk, true).map(|_| ())
            } else {
                open::<FeedbackPacket>(&b[..n], kk, true).map(|_| ())
            };
            assert!(r.is_err(), "keyed={keyed} bits {bits:?}");
        }
    }
}

#[test]
fn wrong_key_and_mode_mismatch_are_refused_as_mac() {
    let (a, b) = (key(1), key(2));
    let mut buf = [0u8; MAX_LEN];
    let n = seal(&fwd(1), ids(3), Some(&a), &mut buf);
    assert!(open::<ForwardPacket>(&buf[..n], Some(&a), true).is_ok());
    assert_eq!(
        open::<ForwardPacket>(&buf[..n], Some(&b), true),
        Err(Reject::Mac)
    );
    assert_eq!(
        open::<ForwardPacket>(&buf[..n], None, true),
        Err(Reject::Mac)
    );
    let n = seal(&fwd(1), ids(3), None, &mut buf);
    assert_eq!(
        open::<ForwardPacket>(&buf[..n], Some(&a), true),
        Err(Reject::Mac)
    );
    // The MAC is checked before decoding: a datagram under the wrong key whose every other
    // byte is wrong too is refused for its MAC.
    let mut junk = [0xEEu8; FORWARD_LEN];
    assert_eq!(
        open::<ForwardPacket>(&junk, Some(&a), true),
        Err(Reject::Mac)
    );
    // ... and a correctly MACed datagram of bad content for its content.
    junk[..FORWARD_LEN - TAG_LEN].fill(0);
    let t = a.tag(&junk[..FORWARD_LEN - TAG_LEN]);
    junk[FORWARD_LEN - TAG_LEN..].copy_from_slice(&t);
    assert_eq!(
        open::<ForwardPacket>(&junk, Some(&a), true),
        Err(Reject::Magic)
    );
    // Keys of different lengths with a common prefix differ.
    let long = Key::new(&[1; 33]).unwrap();
    let n = seal(&fwd(1), ids(3), Some(&a), &mut buf);
    assert_eq!(
        open::<ForwardPacket>(&buf[..n], Some(&long), true),
        Err(Reject::Mac)
    );
}

fn sealed_fwd(p: &ForwardPacket, session: u64, k: &Key) -> Vec<u8> {
    let mut buf = [0u8; MAX_LEN];
    let n = seal(p, ids(session), Some(k), &mut buf);
    buf[..n].to_vec()
}

#[test]
fn replays_inside_and_outside_the_window_are_refused() {
    let k = key(4);
    let mut rx: Receiver<ForwardPacket> = Receiver::new(Some(k.clone()), 0.5, false).unwrap();
    let d = |s: u64| sealed_fwd(&fwd(s), 11, &k);
    for s in 0..200 {
        assert_eq!(rx.receive(&d(s), s as f64 * 1e-3), Ok(Receipt::Fresh));
    }
    // Inside the window (136..=199): replayed.
    for s in [199, 150, 136] {
        assert_eq!(rx.receive(&d(s), 0.2), Err(Reject::Replay), "{s}");
    }
    // Outside it: stale, however far back.
    for s in [135, 100, 0] {
        assert_eq!(rx.receive(&d(s), 0.2), Err(Reject::Stale), "{s}");
    }
    // A late packet never seen, inside the window, is taken (and is Old to the holder).
    let mut rx2: Receiver<ForwardPacket> = Receiver::new(Some(k.clone()), 0.5, false).unwrap();
    assert_eq!(rx2.receive(&d(100), 0.0), Ok(Receipt::Fresh));
    assert_eq!(
        rx2.receive(&d(100 - REPLAY_WINDOW + 1), 0.0),
        Ok(Receipt::Old)
    );
    assert_eq!(
        rx2.receive(&d(100 - REPLAY_WINDOW + 1), 0.0),
        Err(Reject::Replay)
    );
    assert_eq!(
        rx2.receive(&d(100 - REPLAY_WINDOW), 0.0),
        Err(Reject::Stale)
    );
    let s = rx.stats();
    assert_eq!(
        (
            s.rejected.get(Reject::Replay),
            s.rejected.get(Reject::Stale),
            s.packets_accepted
        ),
        (3, 3, 200)
    );
    // A whole recorded stream replayed: nothing taken.
    for s in 0..200 {
        assert!(rx.receive(&d(s), 0.3).is_err());
    }
    assert_eq!(rx.stats().packets_accepted, 200);
    // Without a key there is no window: a duplicate is simply not fresher.
    let mut plain: Receiver<ForwardPacket> = Receiver::new(None, 0.5, false).unwrap();
    let p = fwd_datagram(&fwd(5));
    assert_eq!(plain.receive(&p, 0.0), Ok(Receipt::Fresh));
    assert_eq!(plain.receive(&p, 0.0), Ok(Receipt::Old));
}

#[test]
fn a_new_session_is_taken_only_after_t_max_of_silence() {
    let k = key(8);
    let t_max = 0.5;
    let mut rx: Receiver<ForwardPacket> = Receiver::new(Some(k.clone()), t_max, false).unwrap();
    let (a, b, c) = (0xAAAA, 0xBBBB, 0xCCCC);
    for s in 0..100 {
        assert_eq!(
            rx.receive(&sealed_fwd(&fwd(50_000 + s), a, &k), s as f64 * 1e-3),
            Ok(Receipt::Fresh)
        );
    }
    let last = 0.099;
    assert_eq!(rx.gate().current(), Some(a));
    // Session b (a restarted peer, from seq 0) while a is live, and at exactly t_max.
    assert_eq!(
        rx.receive(&sealed_fwd(&fwd(0), b, &k), last + 0.1),
        Err(Reject::Session)
    );
    assert_eq!(
        rx.receive(&sealed_fwd(&fwd(1), b, &k), last + 0.9 * t_max),
        Err(Reject::Session)
    );
    // Replays of a's stream do not keep a alive.
    for s in 0..50 {
        assert!(rx
            .receive(&sealed_fwd(&fwd(50_000 + s), a, &k), last + 0.3)
            .is_err());
    }
    // After more than t_max of silence from a: b is taken, its stream held from 0.
    assert_eq!(
        rx.receive(&sealed_fwd(&fwd(2), b, &k), last + t_max + 1e-3),
        Ok(Receipt::Fresh)
    );
    assert_eq!(
        (
            rx.gate().current(),
            rx.gate().changes(),
            rx.held().map(|p| p.seq)
        ),
        (Some(b), 1, Some(2))
    );
    assert_eq!(
        rx.receive(&sealed_fwd(&fwd(3), b, &k), last + t_max + 2e-3),
        Ok(Receipt::Fresh)
    );
    // The old session a, recorded and replayed after b falls silent: refused for good.
    let t = last + 10.0;
    assert_eq!(
        rx.receive(&sealed_fwd(&fwd(50_100), a, &k), t),
        Err(Reject::Session)
    );
    // A third session after b's silence is taken.
    assert_eq!(
        rx.receive(&sealed_fwd(&fwd(0), c, &k), t),
        Ok(Receipt::Fresh)
    );
    assert_eq!(rx.gate().changes(), 2);
    let s = rx.stats();
    assert_eq!(s.rejected.get(Reject::Session), 3);
    assert_eq!(
        s.rejected.get(Reject::Replay) + s.rejected.get(Reject::Stale),
        50
    );

    // The gate alone: First, Same, New; a NaN clock never takes a new session.
    let mut g = SessionGate::new(t_max, true).unwrap();
    assert_eq!(g.admit(ids(1), 0, 0.0), Ok(Admitted::First));
    assert_eq!(g.admit(ids(1), 1, 0.1), Ok(Admitted::Same));
    assert_eq!(g.admit(ids(2), 0, f64::NAN), Err(Reject::Session));
    assert_eq!(g.admit(ids(2), 0, 0.7), Ok(Admitted::New));
    assert_eq!(g.last_heard(), 0.7);
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(SessionGate::new(bad, true).is_err());
        assert!(Receiver::<FeedbackPacket>::new(None, bad, false).is_err());
    }
}

/// A key file of `bytes`, its owner's alone (`chmod 600`).
fn temp_file(name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = std::env::temp_dir().join(format!("teleop-net-{}-{name}", std::process::id()));
    std::fs::write(&p, bytes).unwrap();
    set_mode(&p, 0o600);
    p
}

#[cfg(unix)]
fn set_mode(p: &std::path::Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(p, std::fs::Permissions::from_mode(mode)).unwrap();
}

#[cfg(not(unix))]
fn set_mode(_: &std::path::Path, _: u32) {}

#[test]
fn key_files() {
    let secret = b"correct-horse-battery-staple-0123456789";
    let p = temp_file("good", secret);
    let k = load_key(&p).unwrap();
    assert_eq!(k.tag(b"x"), Key::new(secret).unwrap().tag(b"x"));
    assert_eq!(format!("{k:?}"), "Key(<redacted>)");
    let p16 = temp_file("16", &secret[..KEY_MIN]);
    assert!(load_key(&p16).is_ok());
    let p15 = temp_file("15", &secret[..KEY_MIN - 1]);
    let big = temp_file("big", &vec![7u8; KEY_MAX + 1]);
    let errs = [
        load_key(&p15).unwrap_err(),
        load_key(&big).unwrap_err(),
        load_key(std::env::temp_dir().join("teleop-net-no-such-key")).unwrap_err(),
    ];
    for e in &errs {
        let text = format!("{e} {e:?}");
        assert!(
            matches!(e, Error::Config { field, .. } if field == "key_file"),
            "{text}"
        );
        assert!(!text.contains("correct-horse"), "{text}");
    }
    assert!(errs[0].to_string().contains("15 bytes"), "{}", errs[0]);
    let max = temp_file("max", &vec![7u8; KEY_MAX]);
    assert!(load_key(&max).is_ok());
    // A key the group or others may read or write is refused, the mode named.
    #[cfg(unix)]
    for mode in [0o640, 0o604, 0o620, 0o644, 0o666] {
        set_mode(&p, mode);
        let e = load_key(&p).unwrap_err();
        assert!(
            matches!(&e, Error::Config { field, .. } if field == "key_file"),
            "{e}"
        );
        assert!(e.to_string().contains(&format!("mode {mode:o}")), "{e}");
        assert!(e.to_string().contains("chmod 600"), "{e}");
    }
    set_mode(&p, 0o400);
    assert!(load_key(&p).is_ok(), "read-only for the owner is fine");
    for f in [p, p16, p15, big, max] {
        let _ = std::fs::remove_file(f);
    }
    // Session ids from the OS differ.
    let (a, b) = (auth::session_id().unwrap(), auth::session_id().unwrap());
    assert_ne!(a, b);
}

const LOCAL: &str = "127.0.0.1:0";

fn settings(t_max: f64) -> LinkSettings {
    LinkSettings::new(LOCAL.parse().unwrap(), LOCAL.parse().unwrap(), t_max)
}

/// A master and a slave link on ephemeral ports of 127.0.0.1, each the other's peer.
fn pair(km: Option<Key>, ks: Option<Key>) -> (MasterLink, SlaveLink) {
    let mut m = MasterLink::new(&settings(0.5), km).unwrap();
    let mut s = SlaveLink::new(&settings(0.5), ks).unwrap();
    s.set_peer(m.local_addr().unwrap()).unwrap();
    m.set_peer(s.local_addr().unwrap()).unwrap();
    (m, s)
}

/// Exchange `n` packets each way, polling as they go; bounded by 10 s.
fn exchange(m: &mut MasterLink, s: &mut SlaveLink, from: u64, n: u64, t0: Instant) -> (u64, u64) {
    let (mut fresh_m, mut fresh_s) = (0, 0);
    for k in from..from + n {
        let now = t0.elapsed().as_secs_f64();
        assert_eq!(m.send(&fwd(k), now), link_sent());
        assert_eq!(s.send(&fb(k), now), link_sent());
        std::thread::sleep(Duration::from_micros(50));
        fresh_s += u64::from(s.poll(now).is_some());
        fresh_m += u64::from(m.poll(now).is_some());
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline
        && (m.held().map(|p| p.seq) != Some(from + n - 1)
            || s.held().map(|p| p.seq) != Some(from + n - 1))
    {
        std::thread::sleep(Duration::from_millis(1));
        let now = t0.elapsed().as_secs_f64();
        fresh_s += u64::from(s.poll(now).is_some());
        fresh_m += u64::from(m.poll(now).is_some());
    }
    (fresh_m, fresh_s)
}

/// The handshake alone: `talker` sends `packet` until `listener` has heard it, so that
/// the listener's datagrams carry the talker's session (and are taken from the first).
fn hears<Tx: Wire, Rx: Wire>(listener: &mut Link<Tx, Rx>, talker: &mut Link<Rx, Tx>, packet: &Rx) {
    let deadline = Instant::now() + Duration::from_secs(5);
    while listener.receiver().heard_id() != talker.session() && Instant::now() < deadline {
        talker.send(packet, 0.0);
        std::thread::sleep(Duration::from_millis(1));
        listener.poll(0.0);
    }
    assert_eq!(listener.receiver().heard_id(), talker.session());
}

/// [`hears`]: the master hears the slave.
fn master_hears(m: &mut MasterLink, s: &mut SlaveLink) {
    hears(m, s, &fb(0));
}

fn link_sent() -> teleop_core::net::link::Sent {
    teleop_core::net::link::Sent::Sent
}

#[test]
fn two_links_on_loopback_exchange_packets() {
    for keyed in [true, false] {
        let k = keyed.then(|| key(11));
        let (mut m, mut s) = pair(k.clone(), k);
        assert_ne!(m.session(), s.session());
        let t0 = Instant::now();
        let (fm, fs) = exchange(&mut m, &mut s, 0, 250, t0);
        assert!(fm > 0 && fs > 0);
        assert_eq!(m.held().map(|p| p.seq), Some(249));
        assert_eq!(s.held().map(|p| p.seq), Some(249));
        // Bit-exact through the socket.
        assert_eq!(fb_bits(m.held().unwrap()), fb_bits(&fb(249)));
        assert_eq!(fwd_bits(s.held().unwrap()), fwd_bits(&fwd(249)));
        for (rx, tx) in [(m.rx_stats(), s.tx_stats()), (s.rx_stats(), m.tx_stats())] {
            assert_eq!(tx.packets_tx, 250);
            // Refused: only the handshake's, the first datagrams sent before their sender
            // had heard this side (one, or a few when a poll comes before they arrive).
            let handshake = rx.rejected.get(Reject::Session);
            assert_eq!(rx.rejected.total(), handshake, "{rx:?}");
            assert!((1..=3).contains(&handshake), "{rx:?}");
            assert_eq!(rx.packets_rx, rx.packets_accepted + handshake);
            // Loopback loses nothing here; a datagram not read yet would show as fewer.
            assert_eq!(rx.packets_rx, 250, "keyed={keyed}");
        }
        assert_eq!(m.receiver().gate().current(), Some(s.session()));
        assert_eq!(s.receiver().gate().current(), Some(m.session()));
        assert_eq!(m.receiver().keyed(), keyed);
        // Nothing waiting: a poll reads nothing.
        assert!(m.poll(t0.elapsed().as_secs_f64()).is_none());
    }
}

#[test]
fn links_with_different_keys_exchange_nothing() {
    for (km, ks) in [
        (Some(key(1)), Some(key(2))),
        (Some(key(1)), None),
        (None, Some(key(2))),
    ] {
        let (mut m, mut s) = pair(km, ks);
        let t0 = Instant::now();
        for k in 0..200 {
            let now = t0.elapsed().as_secs_f64();
            m.send(&fwd(k), now);
            s.send(&fb(k), now);
            std::thread::sleep(Duration::from_micros(50));
            assert!(m.poll(now).is_none());
            assert!(s.poll(now).is_none());
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline
            && (m.rx_stats().packets_rx < 200 || s.rx_stats().packets_rx < 200)
        {
            std::thread::sleep(Duration::from_millis(1));
            assert!(m.poll(1.0).is_none() && s.poll(1.0).is_none());
        }
        for rx in [m.rx_stats(), s.rx_stats()] {
            assert_eq!(rx.packets_rx, 200);
            assert_eq!(rx.packets_accepted, 0);
            assert_eq!(rx.rejected.get(Reject::Mac), 200, "{rx:?}");
        }
        assert!(m.held().is_none() && s.held().is_none());
    }
}

#[test]
fn a_restarted_slave_resumes_after_t_max() {
    let k = key(12);
    let (mut m, mut s) = pair(Some(k.clone()), Some(k.clone()));
    let t0 = Instant::now();
    exchange(&mut m, &mut s, 0, 100, t0);
    let first = s.session();
    let port = s.local_addr().unwrap();
    drop(s);
    // The slave restarts on the same port, with a new session, numbering from 0. Times are
    // the caller's: the master is told that 0.2 s, then 0.6 s of silence passed.
    let mut s2 = SlaveLink::new(
        &LinkSettings::new(port, m.local_addr().unwrap(), 0.5),
        Some(k),
    )
    .unwrap();
    assert_ne!(s2.session(), first);
    // The new slave hears the master (its handshake: its datagrams then carry the
    // master's session).
    hears(&mut s2, &mut m, &fwd(100));
    let last = m.receiver().gate().last_heard();
    let refused = m.rx_stats().rejected.get(Reject::Session);
    let wait = |m: &mut MasterLink, t: f64, n: u64| {
        let deadline = Instant::now() + Duration::from_secs(5);
        while m.rx_stats().packets_rx < n && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(1));
            m.poll(t);
        }
    };
    let rx0 = m.rx_stats().packets_rx;
    s2.send(&fb(0), 0.0);
    wait(&mut m, last + 0.2, rx0 + 1);
    assert_eq!(m.rx_stats().rejected.get(Reject::Session), refused + 1);
    assert_eq!(m.held().map(|p| p.seq), Some(99));
    s2.send(&fb(1), 0.001);
    wait(&mut m, last + 0.6, rx0 + 2);
    assert_eq!(m.held().map(|p| p.seq), Some(1));
    assert_eq!(m.receiver().gate().current(), Some(s2.session()));
    assert_eq!(m.receiver().gate().changes(), 1);
}

#[test]
fn a_garbage_flood_is_rejected_and_counted() {
    let k = key(13);
    for keyed in [true, false] {
        let kk = keyed.then(|| k.clone());
        let (mut m, mut s) = pair(kk.clone(), kk);
        master_hears(&mut m, &mut s);
        let flood = UdpSocket::bind(LOCAL).unwrap();
        let target: SocketAddr = s.local_addr().unwrap();
        assert!(target.ip().is_loopback());
        let mut rng = XorShift(0xF100_D000 + u64::from(keyed));
        let mut buf = [0u8; 400];
        let t0 = Instant::now();
        const GARBAGE: u64 = 1000;
        let mut genuine = 0;
        for i in 0..GARBAGE {
            let len = match i % 3 {
                0 => rng.below(401) as usize,
                1 => FORWARD_LEN,
                _ => FEEDBACK_LEN,
            };
            rng.fill(&mut buf[..len]);
            if len >= 8 && i.is_multiple_of(2) {
                buf[..4].copy_from_slice(&MAGIC);
                buf[4] = VERSION;
                buf[5] = 1;
            }
            flood.send_to(&buf[..len], target).unwrap();
            // A genuine packet every 20 datagrams, and a poll: the link keeps working.
            if i.is_multiple_of(20) {
                let now = t0.elapsed().as_secs_f64();
                m.send(&fwd(genuine), now);
                genuine += 1;
                std::thread::sleep(Duration::from_micros(200));
                s.poll(now);
            }
        }
        let deadline = Instant::now() + Duration::from_secs(10);
        while s.rx_stats().packets_rx < GARBAGE + genuine && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(1));
            s.poll(t0.elapsed().as_secs_f64());
        }
        let rx = s.rx_stats();
        assert_eq!(rx.packets_rx, GARBAGE + genuine, "keyed={keyed} {rx:?}");
        assert_eq!(rx.packets_accepted, genuine);
        assert_eq!(rx.rejected.total(), GARBAGE);
        assert_eq!(s.held().map(|p| p.seq), Some(genuine - 1));
        if keyed {
            // Every right-sized datagram failed its MAC; the rest their size.
            assert_eq!(
                rx.rejected.get(Reject::Mac) + rx.rejected.get(Reject::Size),
                GARBAGE
            );
        }
        assert!(rx.rejected.get(Reject::Size) > 0);
    }
}

#[test]
fn a_link_without_a_key_is_loopback_only() {
    let off: SocketAddr = "192.0.2.1:9".parse().unwrap(); // TEST-NET-1: nothing is sent.
    let mut st = settings(0.5);
    st.peer = off;
    let e = MasterLink::new(&st, None).unwrap_err();
    assert!(
        matches!(&e, Error::Config { field, .. } if field == "key_file"),
        "{e}"
    );
    assert!(MasterLink::new(&st, Some(key(1))).is_ok());
    st.insecure = true;
    assert!(MasterLink::new(&st, None).is_ok());
    let mut m = MasterLink::new(&settings(0.5), None).unwrap();
    assert!(m.set_peer(off).is_err());
    assert_eq!(m.peer(), LOCAL.parse::<SocketAddr>().unwrap());
    let mut st = settings(0.5);
    st.max_per_poll = 0;
    assert!(SlaveLink::new(&st, None).is_err());
    st.max_per_poll = 1;
    st.t_max = -1.0;
    assert!(SlaveLink::new(&st, None).is_err());
}

#[test]
fn one_poll_reads_at_most_max_per_poll() {
    let mut st = settings(0.5);
    st.max_per_poll = 7;
    let mut s = SlaveLink::new(&st, None).unwrap();
    let mut m = MasterLink::new(&settings(0.5), None).unwrap();
    m.set_peer(s.local_addr().unwrap()).unwrap();
    s.set_peer(m.local_addr().unwrap()).unwrap();
    master_hears(&mut m, &mut s);
    for k in 0..20 {
        m.send(&fwd(k), 0.0);
    }
    std::thread::sleep(Duration::from_millis(20));
    s.poll(0.0);
    assert_eq!(s.rx_stats().packets_rx, 7);
    let deadline = Instant::now() + Duration::from_secs(5);
    while s.rx_stats().packets_rx < 20 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(1));
        s.poll(0.0);
    }
    assert_eq!(s.held().map(|p| p.seq), Some(19));
}

#[allow(dead_code)]
fn _link_is_generic(_: Link<ForwardPacket, FeedbackPacket>) {}

/// The handshake: a receiver with its own session takes a first or new peer session only
/// from a datagram that has heard it, so a recording of an earlier run, played to a
/// receiver that has not heard the genuine peer yet, is refused whole.
#[test]
fn a_recording_replayed_to_a_fresh_receiver_is_refused() {
    let k = key(21);
    let seal_fwd = |seq: u64, session: u64, heard: u64| {
        let mut b = [0u8; MAX_LEN];
        let n = seal(&fwd(seq), Ids { session, heard }, Some(&k), &mut b);
        b[..n].to_vec()
    };
    // Yesterday's run: master session 1 talking to a slave of session 10.
    let recording: Vec<Vec<u8>> = (0..200).map(|s| seal_fwd(s, 1, 10)).collect();
    let mut then = Receiver::<ForwardPacket>::new(Some(k.clone()), 0.5, false)
        .unwrap()
        .with_own(10);
    assert_eq!(then.receive(&recording[0], 0.0), Ok(Receipt::Fresh));
    // Today's slave, session 11, fresh: the recording is refused, every datagram of it,
    // and however long it plays.
    let mut now = Receiver::<ForwardPacket>::new(Some(k.clone()), 0.5, false)
        .unwrap()
        .with_own(11);
    for (i, d) in recording.iter().enumerate() {
        assert_eq!(now.receive(d, 0.01 * i as f64), Err(Reject::Session), "{i}");
    }
    assert!(now.held().is_none() && now.gate().current().is_none());
    // It says what it has heard (the recording's session), which today's master does not
    // echo: its first datagram, before it has heard this slave, is refused too...
    assert_eq!(now.heard_id(), 1);
    assert_eq!(now.receive(&seal_fwd(0, 2, 0), 2.0), Err(Reject::Session));
    assert_eq!(now.heard_id(), 2);
    // ... and once it has heard the slave, taken at once, the recording after it still not.
    assert_eq!(now.receive(&seal_fwd(1, 2, 11), 2.001), Ok(Receipt::Fresh));
    assert_eq!(now.gate().current(), Some(2));
    assert_eq!(now.heard_id(), 2);
    assert_eq!(now.receive(&recording[199], 2.002), Err(Reject::Session));
    // The current session's datagrams need not echo (they did once): a stale `heard` of
    // the current session is taken.
    assert_eq!(now.receive(&seal_fwd(2, 2, 0), 2.003), Ok(Receipt::Fresh));
    // After more than t_max of silence a new session is taken only if it has heard us.
    assert_eq!(now.receive(&seal_fwd(0, 3, 10), 3.0), Err(Reject::Session));
    assert_eq!(now.receive(&seal_fwd(1, 3, 11), 3.001), Ok(Receipt::Fresh));
    assert_eq!(now.gate().current(), Some(3));
    assert_eq!(now.gate().changes(), 1);
    // A receiver without its own session (tested on its own) checks no handshake.
    let mut bare = Receiver::<ForwardPacket>::new(Some(k.clone()), 0.5, false).unwrap();
    assert_eq!(bare.receive(&recording[0], 0.0), Ok(Receipt::Fresh));
}
