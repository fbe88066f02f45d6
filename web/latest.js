// "Newest request wins": a card that asks the server again before an earlier answer came back
// drops the earlier answer, so a slow reply never draws over what the user asked for since.

export class Latest {
  #newest = 0;

  // A new request: the tickets of every earlier one stop being current.
  begin() {
    return ++this.#newest;
  }

  // Every request begun so far stops being current, with no new one yet.
  cancel() {
    this.#newest++;
  }

  // A ticket for work that belongs to the request now current: it goes stale with that one.
  join() {
    return this.#newest;
  }

  isCurrent(ticket) {
    return ticket === this.#newest;
  }
}
