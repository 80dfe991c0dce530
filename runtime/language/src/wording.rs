//! A request's wording as the router compares it: the courtesy around the command left
//! out.
//!
//! "Would you grasp the cup full of tea?" and "grasp the cup full of tea" ask for the
//! same thing, but a sentence embedding places the first nearer other polite questions
//! than the plain command, so a courteous paraphrase can score outside its skill's
//! threshold. Utterances, counter-examples and queries are all embedded as
//! [`routing_text`], so the framing of a request weighs nothing on either side.

/// Openings that address the robot or ask politely and say nothing of the action,
/// longest first where one begins another. They are stripped one after another, so
/// "could you please" and "hey robot" need no entries of their own.
const OPENINGS: [&str; 22] = [
    "it would be great if you could",
    "i would like you to",
    "would you mind",
    "i'd like you to",
    "i need you to",
    "i want you to",
    "go ahead and",
    "could you",
    "would you",
    "can you",
    "will you",
    "you can",
    "kindly",
    "please",
    "robot",
    "okay",
    "just",
    "hey",
    "now",
    "plz",
    "pls",
    "ok",
];

/// Endings of the same kind, tag questions among them ("…, would you?").
const ENDINGS: [&str; 14] = [
    "if you could",
    "if you can",
    "would you",
    "could you",
    "will you",
    "can you",
    "right now",
    "thank you",
    "for me",
    "thanks",
    "please",
    "plz",
    "pls",
    "now",
];

/// `text` lower case, without its courteous openings and endings ([`OPENINGS`],
/// [`ENDINGS`]) or its closing punctuation. A text that is nothing but courtesy
/// ("please!") is kept whole, lower case.
///
/// ```
/// use drom_language::routing_text;
///
/// assert_eq!(routing_text("Could you please open the drawer for me?"), "open the drawer");
/// assert_eq!(routing_text("Robot, press the button now."), "press the button");
/// assert_eq!(routing_text("just pick up the red cube"), "pick up the red cube");
/// assert_eq!(routing_text("Thanks!"), "thanks!");
/// ```
pub fn routing_text(text: &str) -> String {
    let whole = text.trim().to_lowercase();
    let mut rest = whole.trim_end_matches(['.', '!', '?', ' ', ',']);
    loop {
        let before = rest;
        if let Some(after) = OPENINGS
            .iter()
            .find_map(|opening| strip_word_prefix(rest, opening))
        {
            rest = after.trim_start_matches([' ', ',']);
        }
        if let Some(before_ending) = ENDINGS
            .iter()
            .find_map(|ending| strip_word_suffix(rest, ending))
        {
            rest = before_ending.trim_end_matches([' ', ',', '.', '!', '?']);
        }
        if rest == before {
            break;
        }
    }
    if rest.is_empty() {
        return whole;
    }
    rest.to_string()
}

/// `text` after `prefix`, where `prefix` ends at a word boundary.
fn strip_word_prefix<'a>(text: &'a str, prefix: &str) -> Option<&'a str> {
    text.strip_prefix(prefix)
        .filter(|after| after.is_empty() || after.starts_with([' ', ',']))
}

/// `text` before `suffix`, where `suffix` starts at a word boundary.
fn strip_word_suffix<'a>(text: &'a str, suffix: &str) -> Option<&'a str> {
    text.strip_suffix(suffix)
        .filter(|before| before.is_empty() || before.ends_with([' ', ',']))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn courtesy_goes_and_the_command_stays() {
        for (text, core) in [
            ("Would you mind opening the drawer?", "opening the drawer"),
            ("please, please press it", "press it"),
            ("hey robot, stir the bowl, thank you!", "stir the bowl"),
            ("Close the drawer, pls.", "close the drawer"),
            ("I need you to hold the handle", "hold the handle"),
            (
                "park the cube in the drawer, would you?",
                "park the cube in the drawer",
            ),
        ] {
            assert_eq!(routing_text(text), core, "{text}");
        }
    }

    #[test]
    fn words_that_only_begin_like_courtesy_stay() {
        // "nowhere" opens with "now", "justify" with "just", "okra" with "ok".
        for text in ["nowhere to put it", "justify the cubes", "okra in the bowl"] {
            assert_eq!(routing_text(text), text);
        }
        assert_eq!(routing_text("put the cube down"), "put the cube down");
        assert_eq!(routing_text("hand it over"), "hand it over");
    }

    #[test]
    fn a_request_of_courtesy_alone_is_kept() {
        assert_eq!(routing_text("Please."), "please.");
        assert_eq!(routing_text("   "), "");
        assert_eq!(routing_text("?!"), "?!");
    }
}
