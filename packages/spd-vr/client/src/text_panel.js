// A flat panel of text lines drawn on a canvas texture (the task prompt, status and cues in the headset).
import * as THREE from 'three';

export class TextPanel {
  constructor(widthM, heightM, widthPx, heightPx) {
    this.canvas = document.createElement('canvas');
    this.canvas.width = widthPx;
    this.canvas.height = heightPx;
    this.ctx = this.canvas.getContext('2d');
    this.texture = new THREE.CanvasTexture(this.canvas);
    this.texture.colorSpace = THREE.SRGBColorSpace;
    const material = new THREE.MeshBasicMaterial({ map: this.texture, transparent: true, depthTest: false });
    this.mesh = new THREE.Mesh(new THREE.PlaneGeometry(widthM, heightM), material);
    this.mesh.renderOrder = 10;
  }

  // lines: [{text, size (px), bold, color}]; long lines wrap.
  draw(lines, background = 'rgba(10,12,16,0.8)') {
    const { ctx, canvas } = this;
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    ctx.fillStyle = background;
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    let y = 16;
    for (const line of lines) {
      ctx.font = `${line.bold ? 'bold ' : ''}${line.size}px sans-serif`;
      ctx.fillStyle = line.color || '#f0f0f0';
      ctx.textBaseline = 'top';
      for (const row of wrap(ctx, line.text, canvas.width - 40)) {
        ctx.fillText(row, 20, y);
        y += line.size * 1.2;
      }
    }
    this.texture.needsUpdate = true;
  }
}

function wrap(ctx, text, maxWidth) {
  const rows = [];
  let row = '';
  for (const word of String(text).split(' ')) {
    const next = row ? `${row} ${word}` : word;
    if (ctx.measureText(next).width > maxWidth && row) { rows.push(row); row = word; } else row = next;
  }
  if (row) rows.push(row);
  return rows;
}
