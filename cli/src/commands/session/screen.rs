//! What the console shows: the trial to run, the live status of the hand and the object, the
//! reach waiting for a decision and its doubts, the keys, the decisions so far. The last line
//! is a fixed-format status line a script (the tests' operator) can read.

use bus_types::MocapFrame;
use capture_protocol::{Console, Phase, PlannedTrial, Protocol};
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Paragraph, Wrap};
use ratatui::Frame;

/// Everything drawn besides the console's own state.
pub struct View<'a> {
    pub console: &'a Console<MocapFrame>,
    pub out: &'a str,
    /// Frames the bus did not deliver (gaps in the source's sequence).
    pub lost_frames: u64,
    /// The latest frame's age (ms), none before the first.
    pub frame_age_ms: Option<f64>,
    /// The answer to the last key (a refusal says why).
    pub message: &'a str,
    /// The latest decisions, newest last.
    pub recent: &'a [String],
}

pub fn describe(protocol: &Protocol, trial: &PlannedTrial) -> String {
    let object = protocol.catalogue.objects.get(trial.object_id as usize).map(|o| o.name.as_str()).unwrap_or("?");
    format!(
        "trial {} of {}: subject {}, {}, {} grasp",
        trial.index + 1,
        protocol.trials.len(),
        trial.subject,
        object,
        protocol.catalogue.preshape_name(trial.preshape)
    )
}

/// The status line: `status: phase=<code> trial=<n> flags=<codes> accepted=<n> flagged=<n>
/// redone=<n> skipped=<n>` (trial 1-based; `-` when none).
pub fn status_line(console: &Console<MocapFrame>) -> String {
    let trial = console.current().map(|t| (t.index + 1).to_string()).unwrap_or_else(|| "-".into());
    let flags = console
        .pending()
        .map(|p| p.flags.iter().map(|f| f.code()).collect::<Vec<_>>().join(","))
        .filter(|f| !f.is_empty())
        .unwrap_or_else(|| "-".into());
    let t = console.tally();
    format!(
        "status: phase={} trial={trial} flags={flags} accepted={} flagged={} redone={} skipped={}",
        console.phase().code(),
        t.accepted,
        t.flagged,
        t.redone,
        t.skipped
    )
}

fn tracked(name: &str, ok: bool) -> Span<'static> {
    if ok {
        Span::styled(format!("{name}: tracked  "), Style::default().fg(Color::Green))
    } else {
        Span::styled(format!("{name}: LOST  "), Style::default().fg(Color::Red).add_modifier(Modifier::BOLD))
    }
}

pub fn draw(frame: &mut Frame, view: &View) {
    let [header, live, pending, keys, recent, status] = Layout::vertical([
        Constraint::Length(4),
        Constraint::Length(4),
        Constraint::Min(4),
        Constraint::Length(3),
        Constraint::Length(7),
        Constraint::Length(1),
    ])
    .areas(frame.area());
    frame.render_widget(trial_panel(view), header);
    frame.render_widget(live_panel(view), live);
    frame.render_widget(pending_panel(view), pending);
    frame.render_widget(
        Paragraph::new(format!(
            "[a] accept  [f] flag for review  [r] redo  [s] skip trial  [p] pause/resume  [q] finish    {}",
            view.message
        ))
        .block(Block::default().borders(Borders::ALL).title(" keys ")),
        keys,
    );
    frame.render_widget(decisions_panel(view), recent);
    frame.render_widget(Paragraph::new(status_line(view.console)), status);
}

/// The trial to do now and the one after it.
fn trial_panel<'a>(view: &View) -> Paragraph<'a> {
    let console = view.console;
    let protocol = console.protocol();
    let next = match console.current() {
        Some(trial) => describe(protocol, trial),
        None => "every planned trial is decided: press q to finish".into(),
    };
    let after = console.upcoming().map(|t| format!("then {}", describe(protocol, t))).unwrap_or_default();
    let title = format!(" mpf session: {} -> {} ", protocol.name, view.out);
    Paragraph::new(vec![
        Line::from(Span::styled(next, Style::default().add_modifier(Modifier::BOLD))),
        Line::from(after),
    ])
    .block(Block::default().borders(Borders::ALL).title(title))
}

/// Tracking, the frame stream and the phase of the reach.
fn live_panel<'a>(view: &View) -> Paragraph<'a> {
    let console = view.console;
    let (hand, object) = console.tracking();
    let phase_style = match console.phase() {
        Phase::BackAtRest => Style::default().fg(Color::Yellow).add_modifier(Modifier::BOLD),
        Phase::Paused => Style::default().fg(Color::Magenta).add_modifier(Modifier::BOLD),
        Phase::Reaching | Phase::Contact | Phase::Returning => Style::default().fg(Color::Cyan),
        _ => Style::default(),
    };
    let age = view.frame_age_ms.map(|a| format!("last frame {a:.0} ms ago")).unwrap_or_else(|| "no frames yet".into());
    let lost = if view.lost_frames > 0 {
        Span::styled(format!("  {} frames lost on the bus", view.lost_frames), Style::default().fg(Color::Red))
    } else {
        Span::raw("")
    };
    Paragraph::new(vec![
        Line::from(vec![
            tracked("hand", hand),
            tracked("object", object),
            Span::raw(format!("{:.0} Hz, {age}", console.rate_hz())),
            lost,
        ]),
        Line::from(vec![Span::raw("phase: "), Span::styled(console.phase().label(), phase_style)]),
    ])
    .block(Block::default().borders(Borders::ALL).title(" live "))
}

/// The reach waiting for a decision, and its doubts.
fn pending_panel<'a>(view: &View) -> Paragraph<'a> {
    let mut lines = Vec::new();
    match view.console.pending() {
        Some(reach) => {
            lines.push(Line::from(format!(
                "{}: reach of {:.2} s found",
                describe(view.console.protocol(), &reach.planned),
                reach.reach_s()
            )));
            if reach.flags.is_empty() {
                lines.push(Line::from(Span::styled("no doubts", Style::default().fg(Color::Green))));
            }
            for flag in &reach.flags {
                lines.push(Line::from(Span::styled(format!("! {flag}"), Style::default().fg(Color::Yellow))));
            }
        }
        None => lines.push(Line::from("waiting for a reach, contact and the hand back at rest")),
    }
    Paragraph::new(lines)
        .wrap(Wrap { trim: true })
        .block(Block::default().borders(Borders::ALL).title(" reach to decide "))
}

/// The latest decisions under the session's tally.
fn decisions_panel<'a>(view: &View) -> Paragraph<'a> {
    let t = view.console.tally();
    let recent_lines: Vec<Line> = view.recent.iter().map(|r| Line::from(r.clone())).collect();
    Paragraph::new(recent_lines).block(Block::default().borders(Borders::ALL).title(format!(
        " decisions: {} accepted, {} flagged, {} redone, {} skipped ",
        t.accepted, t.flagged, t.redone, t.skipped
    )))
}
