// SPD VR client: renders the streamed MuJoCo scene in an immersive-vr WebXR session (Quest 3, hand tracking)
// and sends the 25 XRHand joint poses per hand plus the head pose every XR frame. Without a headset the same
// page is a read-only desktop view with an orbit camera.
//
// Frames: the server streams MuJoCo world poses (z up, quaternions w-x-y-z). They are drawn under one root
// node whose transform (`SceneInfo.world_*`, WebXR y up, x-y-z-w) is the only frame conversion here;
// `setPoseWxyz` is the only place a w-x-y-z quaternion becomes a three.js (x-y-z-w) one. Hand and head poses
// go to the server as WebXR gives them (`local-floor`, x-y-z-w).

import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import {
  MSG, HEADER, POSE_FLOATS, JOINT_FLOATS, HAND_JOINTS, HAND_SIDES, HANDS_FLOATS, HANDS_BYTES,
  HAND_FLAGS, POSE_FLAGS, PROTOCOL_VERSION, MESH_FLAGS,
} from './protocol.generated.js';
import { TextPanel } from './text_panel.js';
import { keyToAction } from './keys.js';

const params = new URLSearchParams(location.search);
const token = params.get('token') || '';

// State exposed for tests and debugging (read-only by convention).
const state = {
  connected: false, connections: 0, canDrive: false, sceneGen: 0, scene: null, bodies: 0,
  meshesReceived: 0, textures: 0, texturesReceived: 0, posesReceived: 0, lastTick: 0, flags: 0, xrSession: false, xrFrames: 0,
  handsSent: 0, lastHandFlags: 0, rendered: 0, status: null, cues: [], protocolMismatch: false,
};
window.spdVr = { state };

// ------------------------------------------------------------------------------------------ renderer

const canvas = document.createElement('canvas');
document.body.appendChild(canvas);
// xrCompatible up front: three.js then never calls makeXRCompatible on session start.
const gl = canvas.getContext('webgl2', { xrCompatible: true, antialias: true, alpha: false });
const renderer = new THREE.WebGLRenderer({ canvas, context: gl, antialias: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
renderer.setSize(window.innerWidth, window.innerHeight);
renderer.xr.enabled = true;
renderer.xr.setReferenceSpaceType('local-floor');

const scene = new THREE.Scene();
scene.background = new THREE.Color(0x202428);
scene.add(new THREE.HemisphereLight(0xffffff, 0x404048, 1.3)); // brighter washes pale colours out to white
const sun = new THREE.DirectionalLight(0xffffff, 1.1);
sun.position.set(0.5, 3, 1);
scene.add(sun);

const camera = new THREE.PerspectiveCamera(60, window.innerWidth / window.innerHeight, 0.02, 50);
camera.position.set(0.0, 1.6, 0.9); // desktop: behind and above the robot bases, like the operator
scene.add(camera); // head-locked panels are children of the camera
const controls = new OrbitControls(camera, canvas);
controls.target.set(0, 0.8, -0.45);
controls.update();

window.addEventListener('resize', () => {
  if (renderer.xr.isPresenting) return;
  camera.aspect = window.innerWidth / window.innerHeight;
  camera.updateProjectionMatrix();
  renderer.setSize(window.innerWidth, window.innerHeight);
});

// The MuJoCo world under one node placed by SceneInfo (the only frame conversion in the client).
const worldRoot = new THREE.Group();
scene.add(worldRoot);
let bodyNodes = []; // POSES order
let textures = new Map(); // MuJoCo texture id -> THREE.DataTexture, for the current scene

function setPoseWxyz(node, f, o) {
  // f: Float32Array of POSE_FLOATS per body: px, py, pz, qw, qx, qy, qz (MuJoCo order)
  node.position.set(f[o], f[o + 1], f[o + 2]);
  node.quaternion.set(f[o + 4], f[o + 5], f[o + 6], f[o + 3]);
}

// Task prompt + target duration in view: a panel above the far side of the table, and a head-locked cue line.
const taskPanel = new TextPanel(1.0, 0.32, 1024, 328);
taskPanel.mesh.position.set(0, 1.55, -1.25);
scene.add(taskPanel.mesh);
const cuePanel = new TextPanel(0.5, 0.08, 1024, 164);
cuePanel.mesh.position.set(0, -0.18, -0.75);
cuePanel.mesh.visible = false;
camera.add(cuePanel.mesh);
let cueUntil = 0;

// The operator's own tracked joints as small spheres (feedback that tracking works).
const jointSpheres = new THREE.InstancedMesh(
  new THREE.SphereGeometry(0.006, 8, 6), new THREE.MeshBasicMaterial({ color: 0x66ccff }), 50);
jointSpheres.count = 0;
scene.add(jointSpheres);

// ------------------------------------------------------------------------------------------ network

let ws = null;
let reconnectDelayMs = 500;

function connect() {
  const scheme = location.protocol === 'https:' ? 'wss' : 'ws';
  ws = new WebSocket(`${scheme}://${location.host}/ws?token=${encodeURIComponent(token)}`);
  ws.binaryType = 'arraybuffer';
  ws.onopen = () => { state.connected = true; state.connections += 1; reconnectDelayMs = 500; updateHud(); };
  ws.onclose = () => {
    state.connected = false;
    updateHud();
    setTimeout(connect, reconnectDelayMs);
    reconnectDelayMs = Math.min(reconnectDelayMs * 2, 5000);
  };
  ws.onmessage = (ev) => (typeof ev.data === 'string' ? onText(JSON.parse(ev.data)) : onBinary(ev.data));
}

function onText(msg) {
  if (msg.type === 'scene') {
    state.protocolMismatch = msg.protocol !== PROTOCOL_VERSION;
    state.sceneGen = msg.scene_gen;
    state.scene = msg;
    state.canDrive = msg.can_drive;
    state.meshesReceived = 0;
    state.texturesReceived = 0;
    state.bodies = msg.bodies.length;
    state.textures = msg.textures || 0;
    for (const node of bodyNodes) disposeNode(node);
    for (const t of textures.values()) t.dispose();
    textures = new Map();
    bodyNodes = msg.bodies.map((b) => {
      const g = new THREE.Group();
      g.name = b.name;
      worldRoot.add(g);
      return g;
    });
    const [px, py, pz] = msg.world_position_xr_m;
    const [qx, qy, qz, qw] = msg.world_quat_xr_xyzw;
    worldRoot.position.set(px, py, pz);
    worldRoot.quaternion.set(qx, qy, qz, qw);
    drawTaskPanel();
  } else if (msg.type === 'status') {
    state.status = msg;
    drawTaskPanel();
  } else if (msg.type === 'cue') {
    state.cues.push(msg);
    if (state.cues.length > 20) state.cues.shift();
    showCue(msg);
  }
  updateHud();
}

function onBinary(buf) {
  const view = new DataView(buf);
  const type = view.getUint8(0);
  if (type === MSG.TEXTURE) {
    const H = HEADER.TEXTURE;
    if (view.getUint32(H.scene_gen, true) !== state.sceneGen) return;
    const w = view.getUint32(H.width, true);
    const h = view.getUint32(H.height, true);
    // Row 0 is v = 0 (as MuJoCo uploads it), which is what a DataTexture without flipY samples.
    const tex = new THREE.DataTexture(new Uint8Array(buf.slice(H.bytes, H.bytes + w * h * 4)), w, h, THREE.RGBAFormat);
    tex.colorSpace = THREE.SRGBColorSpace; // MuJoCo's colours are display values
    tex.wrapS = tex.wrapT = THREE.RepeatWrapping; // MuJoCo's 2-D textures repeat (texrepeat)
    tex.magFilter = THREE.LinearFilter;
    tex.minFilter = THREE.LinearMipmapLinearFilter;
    tex.generateMipmaps = true;
    tex.needsUpdate = true;
    textures.set(view.getUint32(H.texture_id, true), tex);
    state.texturesReceived += 1;
  } else if (type === MSG.MESH) {
    const H = HEADER.MESH;
    if (view.getUint32(H.scene_gen, true) !== state.sceneGen) return;
    const bodyId = view.getUint32(H.body_id, true);
    const nv = view.getUint32(H.n_vertices, true);
    const nf = view.getUint32(H.n_faces, true);
    const nParts = view.getUint32(H.n_parts, true);
    const hasUv = (view.getUint16(H.flags, true) & MESH_FLAGS.UV) !== 0;
    const indexBytes = view.getUint8(H.index_bytes);
    let o = H.bytes;
    const positions = new Float32Array(buf.slice(o, o + nv * 12)); o += nv * 12;
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(positions, 3));
    if (hasUv) { geometry.setAttribute('uv', new THREE.BufferAttribute(new Float32Array(buf.slice(o, o + nv * 8)), 2)); o += nv * 8; }
    // One material per part: its colour (sRGB, as MuJoCo draws it) times its texture, if any.
    const P = HEADER.MESH_PART;
    const materials = [];
    let translucent = false;
    let face0 = 0;
    for (let i = 0; i < nParts; i++, o += P.bytes) {
      const n = view.getUint32(o + P.n_faces, true);
      const texId = view.getInt32(o + P.texture_id, true);
      const a = view.getUint8(o + P.a) / 255;
      const color = new THREE.Color().setRGB(
        view.getUint8(o + P.r) / 255, view.getUint8(o + P.g) / 255, view.getUint8(o + P.b) / 255, THREE.SRGBColorSpace);
      const partTranslucent = a < 1;
      translucent = translucent || partTranslucent;
      materials.push(new THREE.MeshLambertMaterial({
        color, map: texId >= 0 ? textures.get(texId) || null : null, flatShading: true,
        transparent: partTranslucent, opacity: a, depthWrite: !partTranslucent,
        side: partTranslucent ? THREE.FrontSide : THREE.DoubleSide,
      }));
      geometry.addGroup(face0 * 3, n * 3, i);
      face0 += n;
    }
    const faces = indexBytes === 2 ? new Uint16Array(buf.slice(o, o + nf * 6)) : new Uint32Array(buf.slice(o, o + nf * 12));
    geometry.setIndex(new THREE.BufferAttribute(faces, 1));
    const index = state.scene.bodies.findIndex((b) => b.id === bodyId);
    if (index < 0) return;
    const mesh = new THREE.Mesh(geometry, materials);
    if (translucent) mesh.renderOrder = 1; // draw the translucent robot after the opaque scene
    bodyNodes[index].add(mesh);
    state.meshesReceived += 1;
  } else if (type === MSG.POSES) {
    const H = HEADER.POSES;
    if (view.getUint32(H.scene_gen, true) !== state.sceneGen) return;
    const n = view.getUint16(H.n_bodies, true);
    const f = new Float32Array(buf, H.bytes, n * POSE_FLOATS);
    for (let i = 0; i < n && i < bodyNodes.length; i++) setPoseWxyz(bodyNodes[i], f, i * POSE_FLOATS);
    state.flags = view.getUint8(H.flags);
    state.lastTick = view.getUint32(H.tick, true);
    state.posesReceived += 1;
  }
}

function disposeNode(node) {
  node.traverse((o) => {
    if (!o.isMesh) return;
    o.geometry.dispose();
    for (const m of [].concat(o.material)) m.dispose();
  });
  worldRoot.remove(node);
}

function send(msg) { if (ws && ws.readyState === WebSocket.OPEN) ws.send(msg); }
function press(action) { send(JSON.stringify({ type: 'pedal', action })); }
window.spdVr.press = press;

// Keyboard fallback for the pedal (USB foot pedals are keyboards too).
window.addEventListener('keydown', (ev) => {
  const action = keyToAction(ev.key);
  if (action) { press(action); ev.preventDefault(); }
});

// ------------------------------------------------------------------------------------------ panels, HUD

function drawTaskPanel() {
  const s = state.scene;
  const st = state.status;
  const lines = [];
  if (s) lines.push({ text: s.prompt, size: 44, bold: true });
  if (s) {
    const elapsed = st ? st.elapsed_s : 0;
    lines.push({ text: `${s.task}   ${elapsed.toFixed(0)} s / target ${s.target_duration_s.toFixed(0)} s`, size: 34 });
  }
  if (st) {
    const touch = st.contact[0] || st.contact[1] ? '   touching' : '';
    const mode = st.paused ? 'PAUSED' : (state.flags & POSE_FLAGS.RECORDING ? 'recording' : 'not recording');
    lines.push({ text: `${mode}   episode ${st.episode}   checkpoints ${st.checkpoints}   saved ${st.saved}${touch}`, size: 30 });
  }
  if (s && !s.can_drive) lines.push({ text: 'View only: this URL has no session token', size: 30, color: '#ffb040' });
  taskPanel.draw(lines);
}

function showCue(cue) {
  const bad = cue.kind === 'checkpoint_refused' || cue.kind === 'view_only';
  cuePanel.draw([{ text: cue.text, size: 60, bold: true, color: bad ? '#ff6050' : '#80ff90' }], bad ? 'rgba(80,0,0,0.8)' : 'rgba(0,40,0,0.75)');
  cuePanel.mesh.visible = true;
  cueUntil = performance.now() + 2500;
  if (bad) beep();
}

let audio = null;
function beep() {
  try {
    audio = audio || new AudioContext();
    const osc = audio.createOscillator();
    osc.frequency.value = 220;
    osc.connect(audio.destination);
    osc.start();
    osc.stop(audio.currentTime + 0.25);
  } catch (e) { /* no audio: the red panel is the cue */ }
}

const hud = document.getElementById('hud');
function updateHud() {
  if (!hud) return;
  const s = state.scene;
  const st = state.status;
  hud.querySelector('#prompt').textContent = s ? s.prompt : 'connecting...';
  hud.querySelector('#info').textContent = [
    state.connected ? 'connected' : 'disconnected',
    s ? `${s.task} (target ${s.target_duration_s} s)` : '',
    st ? `${st.paused ? 'paused' : 'running'}, episode ${st.episode}, ${st.elapsed_s.toFixed(1)} s` : '',
    s && !s.can_drive ? 'view only' : '',
  ].filter(Boolean).join(' | ');
}

// ------------------------------------------------------------------------------------------ XR

const enterButton = document.getElementById('enter-vr');
async function setupEnterButton() {
  if (!enterButton) return;
  const supported = navigator.xr && (await navigator.xr.isSessionSupported('immersive-vr').catch(() => false));
  enterButton.disabled = !supported;
  enterButton.textContent = supported ? 'Enter VR' : 'VR not available (desktop view)';
  enterButton.addEventListener('click', async () => {
    const session = await navigator.xr.requestSession('immersive-vr', {
      requiredFeatures: ['local-floor'], optionalFeatures: ['hand-tracking'],
    });
    session.addEventListener('end', () => { state.xrSession = false; controls.enabled = true; });
    await renderer.xr.setSession(session);
    state.xrSession = true;
    controls.enabled = false;
  });
}
setupEnterButton();

const handsBuffer = new ArrayBuffer(HANDS_BYTES);
const handsView = new DataView(handsBuffer);
const handsFloats = new Float32Array(handsBuffer, HEADER.HANDS.bytes, HANDS_FLOATS);
let handSeq = 0;
const tmpMatrix = new THREE.Matrix4();

function writePose(o, transform) {
  const p = transform.position;
  const q = transform.orientation;
  handsFloats[o] = p.x; handsFloats[o + 1] = p.y; handsFloats[o + 2] = p.z;
  handsFloats[o + 3] = q.x; handsFloats[o + 4] = q.y; handsFloats[o + 5] = q.z; handsFloats[o + 6] = q.w;
}

function sendTracking(frame) {
  const refSpace = renderer.xr.getReferenceSpace();
  if (!refSpace) return;
  let flags = 0;
  let spheres = 0;
  handsFloats.fill(0);
  const viewer = frame.getViewerPose(refSpace);
  if (viewer) { writePose(0, viewer.transform); flags |= HAND_FLAGS.HEAD; }
  for (const source of frame.session.inputSources) {
    if (!source.hand) continue;
    const sideIndex = HAND_SIDES.indexOf(source.handedness);
    if (sideIndex < 0) continue;
    const base = JOINT_FLOATS + sideIndex * HAND_JOINTS.length * JOINT_FLOATS;
    let complete = true;
    for (let j = 0; j < HAND_JOINTS.length; j++) {
      const space = source.hand.get(HAND_JOINTS[j]);
      const pose = space && frame.getJointPose(space, refSpace);
      if (!pose) { complete = false; break; }
      writePose(base + j * JOINT_FLOATS, pose.transform);
      if (spheres < 50) {
        tmpMatrix.makeTranslation(pose.transform.position.x, pose.transform.position.y, pose.transform.position.z);
        jointSpheres.setMatrixAt(spheres++, tmpMatrix);
      }
    }
    if (complete) flags |= sideIndex === 0 ? HAND_FLAGS.LEFT : HAND_FLAGS.RIGHT;
    else handsFloats.fill(0, base, base + HAND_JOINTS.length * JOINT_FLOATS);
  }
  jointSpheres.count = spheres;
  jointSpheres.instanceMatrix.needsUpdate = true;
  if (!state.canDrive) return;
  const H = HEADER.HANDS;
  handSeq = (handSeq + 1) >>> 0;
  handsView.setUint8(H.type, MSG.HANDS);
  handsView.setUint8(H.flags, flags);
  handsView.setUint16(H.reserved, 0, true);
  handsView.setUint32(H.seq, handSeq, true);
  handsView.setFloat64(H.client_time_ms, performance.now(), true);
  send(handsBuffer);
  state.handsSent += 1;
  state.lastHandFlags = flags;
}

renderer.setAnimationLoop((time, frame) => {
  if (frame) { state.xrFrames += 1; sendTracking(frame); } else if (controls.enabled) controls.update();
  if (cuePanel.mesh.visible && performance.now() > cueUntil) cuePanel.mesh.visible = false;
  renderer.render(scene, camera);
  state.rendered += 1;
});

// Desktop camera at a MuJoCo-world viewpoint: position and target [m] in the world frame (z up), vertical
// field of view [deg]. Tests use it to look from where a MuJoCo camera looks.
window.spdVr.setView = (position, target, fovyDeg) => {
  worldRoot.updateMatrixWorld(true);
  const p = worldRoot.localToWorld(new THREE.Vector3(...position));
  const t = worldRoot.localToWorld(new THREE.Vector3(...target));
  controls.enabled = false;
  camera.position.copy(p);
  camera.up.set(0, 1, 0);
  camera.fov = fovyDeg;
  camera.updateProjectionMatrix();
  camera.lookAt(t);
  camera.updateMatrixWorld(true);
};

window.spdVr.paused = () => (state.flags & POSE_FLAGS.PAUSED) !== 0;
connect();
