//! The lab's episode store as the Episodes tab shows it: list the store
//! named at start (`kata station --store NAME`), see which of its episodes
//! this station does not have, and pull them for training.

use std::collections::BTreeSet;

use super::App;
use crate::app::event::{Effect, StoreListing};
use crate::link::zenoh::store::StoreEntryV1;

/// What the station knows of its store.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StoreView {
    /// The store's name; `None`: the station was started without one.
    pub name: Option<String>,
    /// Its episodes as last listed, in the store's order.
    pub entries: Vec<StoreEntryV1>,
    /// Whether it has been listed since the station started.
    pub listed: bool,
    /// A listing or a pull is under way.
    pub busy: bool,
    /// Why the last listing failed, if it did.
    pub error: Option<String>,
}

impl StoreView {
    /// A view of store `name` (none: no store), not yet listed.
    pub fn new(name: Option<String>) -> Self {
        Self {
            name,
            ..Self::default()
        }
    }
}

impl App {
    /// The store's episodes that are not in the local directory, in the
    /// store's order.
    pub fn store_only(&self) -> Vec<&StoreEntryV1> {
        let here: BTreeSet<&str> = self.episodes.iter().map(|e| e.id.as_str()).collect();
        self.store
            .entries
            .iter()
            .filter(|e| !here.contains(e.entry.id.as_str()))
            .collect()
    }

    fn store_name(&mut self) -> Result<String, Vec<Effect>> {
        match &self.store.name {
            None => Err(self.refuse(
                "no episode store: start the station with --store NAME (and --connect to the \
                 lab's router)",
            )),
            Some(_) if self.store.busy => Err(self.refuse("the store is busy: wait for it")),
            Some(name) => Ok(name.clone()),
        }
    }

    pub(super) fn store_list(&mut self) -> Vec<Effect> {
        match self.store_name() {
            Ok(name) => {
                self.store.busy = true;
                vec![Effect::ListStore(name)]
            }
            Err(refused) => refused,
        }
    }

    /// Pull `ids` from the store (none: every episode it has that this
    /// station does not).
    pub(super) fn store_pull(&mut self, ids: Vec<String>) -> Vec<Effect> {
        let name = match self.store_name() {
            Ok(name) => name,
            Err(refused) => return refused,
        };
        if self.recording.is_some() || self.pending.is_some() {
            return self.refuse("not while recording: pull once the episode is kept");
        }
        let ids = if ids.is_empty() {
            if !self.store.listed {
                return self.refuse("list the store first (s)");
            }
            let missing: Vec<String> = self
                .store_only()
                .iter()
                .map(|e| e.entry.id.clone())
                .collect();
            if missing.is_empty() {
                return self.refuse(format!("every episode of store {name} is here already"));
            }
            missing
        } else {
            ids
        };
        self.store.busy = true;
        let n = ids.len();
        self.log_line(crate::app::event::Notice::info(format!(
            "pulling {n} episode(s) from store {name}"
        )));
        vec![Effect::PullFromStore { store: name, ids }]
    }

    pub(super) fn on_store(&mut self, listing: StoreListing) -> Vec<Effect> {
        self.store.busy = false;
        if self.store.name.as_deref() != Some(listing.store.as_str()) {
            return Vec::new();
        }
        match listing.entries {
            Ok(entries) => {
                self.store.entries = entries;
                self.store.listed = true;
                self.store.error = None;
            }
            Err(why) => self.store.error = Some(why),
        }
        Vec::new()
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{bare_app, episode};
    use super::*;
    use crate::app::event::{Action, Event};

    fn entry(id: &str) -> StoreEntryV1 {
        StoreEntryV1 {
            entry: episode(id, "50").to_disk(),
            sha256: "0".repeat(64),
        }
    }

    fn listed(store: &str, ids: &[&str]) -> Event {
        Event::Store(StoreListing {
            store: store.into(),
            entries: Ok(ids.iter().map(|id| entry(id)).collect()),
        })
    }

    #[test]
    fn without_a_store_listing_and_pulling_are_refused_with_the_flag_to_give() {
        let (mut app, _) = bare_app();
        for action in [Action::StoreList, Action::StorePull(Vec::new())] {
            let fx = app.update(Event::Action(action));
            assert!(
                matches!(&fx[..], [Effect::Refused(why)] if why.contains("--store")),
                "{fx:?}"
            );
        }
    }

    #[test]
    fn pull_asks_for_the_store_episodes_that_are_not_here() {
        let (mut app, _) = bare_app();
        app.store = StoreView::new(Some("lab".into()));
        app.update(Event::Episodes(vec![episode("a-1", "50")]));
        // Nothing listed yet: a pull of "everything missing" needs a listing.
        let fx = app.update(Event::Action(Action::StorePull(Vec::new())));
        assert!(matches!(&fx[..], [Effect::Refused(_)]), "{fx:?}");

        let fx = app.update(Event::Action(Action::StoreList));
        assert_eq!(fx, vec![Effect::ListStore("lab".into())]);
        assert!(app.store.busy);
        // Busy: a second request waits for the first.
        let fx = app.update(Event::Action(Action::StoreList));
        assert!(matches!(&fx[..], [Effect::Refused(_)]), "{fx:?}");

        app.update(listed("lab", &["a-1", "b-1", "b-2"]));
        assert!(!app.store.busy);
        let missing: Vec<&str> = app
            .store_only()
            .iter()
            .map(|e| e.entry.id.as_str())
            .collect();
        assert_eq!(missing, ["b-1", "b-2"]);
        let fx = app.update(Event::Action(Action::StorePull(Vec::new())));
        assert_eq!(
            fx,
            vec![Effect::PullFromStore {
                store: "lab".into(),
                ids: vec!["b-1".into(), "b-2".into()],
            }]
        );
        // Once pulled, nothing is missing and a pull of all is refused.
        app.update(Event::Episodes(
            ["a-1", "b-1", "b-2"].map(|id| episode(id, "50")).to_vec(),
        ));
        app.update(listed("lab", &["a-1", "b-1", "b-2"]));
        assert!(app.store_only().is_empty());
        let fx = app.update(Event::Action(Action::StorePull(Vec::new())));
        assert!(
            matches!(&fx[..], [Effect::Refused(why)] if why.contains("here already")),
            "{fx:?}"
        );
        // Named ids are asked for as given.
        let fx = app.update(Event::Action(Action::StorePull(vec!["c-9".into()])));
        assert_eq!(
            fx,
            vec![Effect::PullFromStore {
                store: "lab".into(),
                ids: vec!["c-9".into()],
            }]
        );
    }

    #[test]
    fn a_failed_listing_keeps_the_last_entries_and_says_why() {
        let (mut app, _) = bare_app();
        app.store = StoreView::new(Some("lab".into()));
        app.update(Event::Action(Action::StoreList));
        app.update(listed("lab", &["b-1"]));
        app.update(Event::Action(Action::StoreList));
        app.update(Event::Store(StoreListing {
            store: "lab".into(),
            entries: Err("no store `lab` answered".into()),
        }));
        assert!(!app.store.busy);
        assert_eq!(app.store.entries.len(), 1);
        assert_eq!(app.store.error.as_deref(), Some("no store `lab` answered"));
    }
}
