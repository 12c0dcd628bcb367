// lilac console, browser side: the on-page pad, the keyboard and the Gamepad API as one stick.
//
// Runs once per page (window.lilacConsole guards it). Everything it sends goes through one
// viser text input (the "lilac-channel" field, hidden here) as JSON:
//   {"z": [x, y], "presses": {button: count}, "said": {"count": n, "recent": [text, ...]},
//    "source": "pad" | "keys" | "gamepad", "seq": n}
// z in [-1, 1]^2 (x right, y up). viser sends every GUI message of a panel through one sender
// that keeps only the latest message of each 50 ms window, so any message may be replaced by
// the next one. Nothing sent here may be lost that way: presses are monotonic counters, and
// utterances (Enter in the utterance box, or its Say button) a count with the last SAID_KEPT
// texts, so the latest message always carries everything the server has not seen. The Drive
// buttons (the canvas's data-buttons, label -> button) and Say are taken from viser for the
// same reason: a click viser sends itself can be replaced by the stick's next message. While the
// stick is off centre the value is re-sent every HEARTBEAT_MS: the server reads a stick it has
// not heard of for 0.5 s as centred, so a frozen or closed page never keeps the arm moving.
//
// Keys (as `lilac teleop --input keyboard`): arrows or WASD move, space gripper, c correction
// (focuses the utterance box), e end correction, m mode, Esc or q stop; ignored while typing.
// Gamepad (W3C standard mapping): left stick, A gripper, B correction, X end correction, Y mode,
// Start stop; dead-band 0.1.
(function () {
  if (window.lilacConsole) return;
  const HEARTBEAT_MS = 200;
  const TICK_MS = 50;  // gamepad polling and the heartbeat check
  const DEAD_BAND = 0.1;
  const SAID_KEPT = 16;
  const KEY_AXES = {
    ArrowRight: [0, 1], KeyD: [0, 1], ArrowLeft: [0, -1], KeyA: [0, -1],
    ArrowUp: [1, 1], KeyW: [1, 1], ArrowDown: [1, -1], KeyS: [1, -1],
  };
  const KEY_BUTTONS = {
    Space: "gripper_toggle", KeyC: "new_correction", KeyE: "end_correction",
    KeyM: "cycle_mode", Escape: "stop", KeyQ: "stop",
  };
  const PAD_BUTTONS = { 0: "gripper_toggle", 1: "new_correction", 2: "end_correction", 3: "cycle_mode", 9: "stop" };
  const state = {
    sources: { pad: [0, 0], keys: [0, 0], gamepad: [0, 0] },
    presses: {}, said: { count: 0, recent: [] }, seq: 0, lastSent: "", lastSentAt: 0, source: "pad",
    held: new Set(), padButtons: {}, dragging: false,
  };

  // The row of a viser input with this label, and its input element.
  function findField(label) {
    const node = [...document.querySelectorAll("label")].find((l) => l.textContent.trim() === label);
    if (!node) return null;
    let row = node.parentElement;
    while (row && !row.querySelector("input,textarea")) row = row.parentElement;
    return row ? { row: row, input: row.querySelector("input,textarea") } : null;
  }

  function findInput(label) {
    const field = findField(label);
    return field ? field.input : null;
  }

  function channel() {
    const field = findField("lilac-channel");
    if (!field) return null;
    field.row.style.display = "none";
    return field.input;
  }

  // A value set as typing would set it, so viser's input sees the change.
  function setInputValue(input, value) {
    const setter = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, "value").set;
    setter.call(input, value);
    input.dispatchEvent(new Event("input", { bubbles: true }));
  }

  function stick() {
    const s = state.sources[state.source];
    return [Math.max(-1, Math.min(1, s[0])), Math.max(-1, Math.min(1, s[1]))];
  }

  function send(force) {
    const input = channel();
    if (!input) return;
    const z = stick();
    const body = JSON.stringify({ z: z, presses: state.presses, said: state.said, source: state.source });
    const now = performance.now();
    const moving = z[0] !== 0 || z[1] !== 0;
    if (!force && body === state.lastSent && !(moving && now - state.lastSentAt >= HEARTBEAT_MS)) return;
    state.seq += 1;
    setInputValue(input, JSON.stringify({ z: z, presses: state.presses, said: state.said, source: state.source, seq: state.seq }));
    state.lastSent = body;
    state.lastSentAt = now;
    drawPad();
  }

  // Every new reading is sent (viser keeps the latest within its 50 ms throttle); the tick only
  // repeats an unchanged held stick.
  function setSource(source, z) {
    state.sources[source] = z;
    if (source === state.source || z[0] !== 0 || z[1] !== 0) state.source = source;
    send(true);
  }

  function press(button) {
    state.presses[button] = (state.presses[button] || 0) + 1;
    if (button === "new_correction") {
      const box = findInput("utterance");
      if (box) setTimeout(() => box.focus(), 0);
    }
    send(true);
  }

  // The utterance box's text, said (an empty box closes the correction prompt on the server).
  function say() {
    const box = findInput("utterance");
    if (!box) return;
    const text = box.value;
    setInputValue(box, "");
    state.said = { count: state.said.count + 1, recent: [...state.said.recent, text].slice(-SAID_KEPT) };
    send(true);
  }

  // The viser button under a click, as a Drive button's name or "say" (null for any other).
  function pageButton(target) {
    const button = target && target.closest ? target.closest("button") : null;
    const canvas = padCanvas();
    if (!button || !canvas) return null;
    const label = button.textContent.trim();
    if (label === "Say") return "say";
    return JSON.parse(canvas.dataset.buttons || "{}")[label] || null;
  }

  window.addEventListener("click", (event) => {
    const name = pageButton(event.target);
    if (!name) return;
    event.preventDefault();
    event.stopImmediatePropagation();  // viser must not send the click as well
    if (name === "say") say(); else press(name);
  }, true);

  // -- the on-page pad ----------------------------------------------------------------------
  function padCanvas() { return document.getElementById("lilac-pad"); }

  function drawPad() {
    const canvas = padCanvas();
    if (!canvas) return;
    const g = canvas.getContext("2d");
    const w = canvas.width, h = canvas.height, r = Math.min(w, h) / 2 - 8;
    g.clearRect(0, 0, w, h);
    g.fillStyle = "#f1f3f5";
    g.beginPath(); g.arc(w / 2, h / 2, r, 0, 2 * Math.PI); g.fill();
    g.lineWidth = 3;
    g.strokeStyle = "rgb(230,38,38)"; g.beginPath(); g.moveTo(w / 2 - r, h / 2); g.lineTo(w / 2 + r, h / 2); g.stroke();
    g.strokeStyle = "rgb(38,204,51)"; g.beginPath(); g.moveTo(w / 2, h / 2 + r); g.lineTo(w / 2, h / 2 - r); g.stroke();
    const z = stick();
    g.fillStyle = "#495057";
    g.beginPath(); g.arc(w / 2 + z[0] * r, h / 2 - z[1] * r, 12, 0, 2 * Math.PI); g.fill();
    canvas.dataset.z = z[0].toFixed(3) + "," + z[1].toFixed(3);
    canvas.dataset.source = state.source;
  }

  function padValue(event) {
    const canvas = padCanvas();
    const box = canvas.getBoundingClientRect();
    const r = Math.min(box.width, box.height) / 2 - 8;
    let x = (event.clientX - box.left - box.width / 2) / r;
    let y = -(event.clientY - box.top - box.height / 2) / r;
    const norm = Math.hypot(x, y);
    if (norm > 1) { x /= norm; y /= norm; }
    return [x, y];
  }

  document.addEventListener("pointerdown", (event) => {
    if (event.target !== padCanvas()) return;
    state.dragging = true;
    event.target.setPointerCapture(event.pointerId);
    setSource("pad", padValue(event));
  });
  document.addEventListener("pointermove", (event) => {
    if (state.dragging && event.target === padCanvas()) setSource("pad", padValue(event));
  });
  const release = (event) => {
    if (!state.dragging) return;
    state.dragging = false;
    setSource("pad", [0, 0]);
  };
  document.addEventListener("pointerup", release);
  document.addEventListener("pointercancel", release);

  // -- the keyboard -------------------------------------------------------------------------
  function typing(event) {
    const t = event.target;
    return t && (t.tagName === "INPUT" || t.tagName === "TEXTAREA" || t.isContentEditable);
  }

  function keyStick() {
    const z = [0, 0];
    for (const code of state.held) if (KEY_AXES[code]) z[KEY_AXES[code][0]] += KEY_AXES[code][1];
    return z;
  }

  window.addEventListener("keydown", (event) => {
    if (event.key === "Enter" && !event.isComposing && event.target === findInput("utterance")) {
      event.preventDefault();  // the form's own submit could be replaced by the stick's next message
      event.stopImmediatePropagation();
      say();
      return;
    }
    if (typing(event)) return;
    if (KEY_AXES[event.code]) {
      state.held.add(event.code);
      setSource("keys", keyStick());
    } else if (KEY_BUTTONS[event.code]) {
      if (!event.repeat) press(KEY_BUTTONS[event.code]);
    } else return;
    event.preventDefault();
    event.stopImmediatePropagation();  // viser's camera keys must not move the view too
  }, true);
  window.addEventListener("keyup", (event) => {
    if (!state.held.delete(event.code)) return;
    setSource("keys", keyStick());
    event.stopImmediatePropagation();
  }, true);
  window.addEventListener("blur", () => { state.held.clear(); setSource("keys", [0, 0]); });

  // -- the Gamepad API ----------------------------------------------------------------------
  function shape(raw) {
    const m = Math.abs(raw);
    return m <= DEAD_BAND ? 0 : Math.sign(raw) * (Math.min(m, 1) - DEAD_BAND) / (1 - DEAD_BAND);
  }

  function gamepads() {
    try {
      return navigator.getGamepads ? [...navigator.getGamepads()].filter(Boolean) : [];
    } catch (error) {  // not allowed here (permissions policy): keys and the pad still work
      return [];
    }
  }

  function tick() {
    const pads = gamepads();
    if (pads.length) {
      const pad = pads[0];
      const z = [shape(pad.axes[0] || 0), -shape(pad.axes[1] || 0)];
      const last = state.sources.gamepad;
      if (z[0] !== last[0] || z[1] !== last[1]) setSource("gamepad", z);
      for (const [index, button] of Object.entries(PAD_BUTTONS)) {
        const down = Boolean(pad.buttons[index] && pad.buttons[index].pressed);
        if (down && !state.padButtons[index]) press(button);
        state.padButtons[index] = down;
      }
    }
    send(false);  // the heartbeat of a held stick
  }

  window.lilacConsole = {
    setStick: (x, y, source) => setSource(source || "pad", [x, y]),
    press: press,
    state: state,
  };
  drawPad();
  setInterval(tick, TICK_MS);
})();
