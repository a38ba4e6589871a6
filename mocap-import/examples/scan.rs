fn main() {
    for path in std::env::args().skip(1) {
        let path = std::path::Path::new(&path);
        match mocap_import::open_take(path, None, None) {
            Err(e) => println!("{}: ERROR {e}", path.display()),
            Ok(mut take) => {
                let h = take.header().clone();
                let mut frame = mocap_import::RawFrame::for_header(&h);
                let mut n = 0;
                let mut seen = 0;
                let mut first = None;
                loop {
                    match take.next_frame(&mut frame) {
                        Ok(true) => {
                            n += 1;
                            seen += frame.markers.iter().filter(|m| m.is_some()).count() + frame.bodies.iter().filter(|m| m.is_some()).count();
                            if first.is_none() { first = frame.markers.iter().flatten().next().copied(); }
                        }
                        Ok(false) => break,
                        Err(e) => { println!("  ERROR at frame {n}: {e}"); break }
                    }
                }
                println!("{}: {:?} {} Hz units {} bodies {:?} markers {} (first {:?}) claimed {:?} frames {n} seen {seen} first {:?} notes {:?}",
                    path.display(), h.format, h.rate_hz, h.units, h.bodies, h.markers.len(), h.markers.first(), h.claimed_frames, first, take.notes());
            }
        }
    }
}
